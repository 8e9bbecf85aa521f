description: "Source chapter 4: the 5 mm square cut (parts/square_5mm.ngc), cross-coupled PID (the source gains, V/mm), cutting load"
rate_hz: 1000
seed: 0
machine: machine_default
path:
  type: gcode
  file: ../parts/square_5mm.ngc   # 4 mm/min, S35000 M3, in the YZ plane (G19)
  origin_mm: [0, 0, 0]
limits:                      # the machine's limits along the path (as program_default)
  feed_mm_min: 120
  rapid_mm_min: 120
  acceleration_mm_s2: 5
  jerk_mm_s3: 50
controller:
  type: ccpid
  gain_unit: V/mm            # the source's gains read as volts per mm (see docs/user-guide.md)
  anti_windup: true
  axes:
    x: {kp: 1.0, ki: 0.01, kd: 0.0005, n: 100}
    y: {kp: 1.5, ki: 0.01, kd: 0.0005, n: 100}
    z: {kp: 1.0, ki: 0.01, kd: 0.0005, n: 100}
  contour: {kp: 0.4, ki: 0.005, kd: 0.0005, n: 100}
gate:
  min_phase_margin_deg: 2.0  # the source's Y PID has about 3 deg (see thesis_ccpid)
disturbance:
  - type: cutting            # slotting with a 2-flute end mill along X (see docs/user-guide.md)
    flutes: 2
    kt_n_mm2: 1500           # tangential and radial cutting coefficients (aluminium, assumed)
    kr_n_mm2: 600
    ploughing_n_mm: 2        # radial edge force per mm of depth of a tooth that forms no chip
    min_chip_um: 0.5         # minimum chip thickness (about 1/3 of a 1.5 um edge radius)
    force_to_volts_v_per_n: 0.1  # not identified in the source: a 10 N/V drive (docs/user-guide.md)
    spindle_axis: x
    surface_mm: 0            # the work surface along the spindle axis
tool_diameter_mm: 0.5        # not stated in the source: a typical micro end mill
settle_s: 0.5
