description: "Source chapter 3 benchmark: 5 mm inclined circle, cross-coupled PID, sinusoidal disturbance"
rate_hz: 1000
seed: 0
machine: machine_default
path:
  type: inclined_circle      # 5 mm circle in the plane tilted 45 deg about X, from the origin
  diameter_mm: 5
  inclination_deg: 45
  axis: x
  start_mm: [0, 0, 0]
limits:                      # along the path; one revolution in about 10 s (see docs/user-guide.md)
  feed_mm_s: 1.6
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
disturbance:
  - type: sinusoid           # 100 um at 75 rad/s added to every axis after the plant
    amplitude_um: 100
    frequency_rad_s: 75
    phase_deg: 0
    axes: [x, y, z]
gate:
  # The source's Y PID on the identified Y model has about 3 deg of phase margin even in
  # continuous time (its derivative gain is small for a near double integrator): a property
  # of the published gains, not of sampling. The gate states it instead of refusing it.
  min_phase_margin_deg: 2.0
