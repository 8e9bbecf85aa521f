description: "Defaults for part programs (millctl run PART.ngc): machine_default, published H-infinity, 1 kHz"
rate_hz: 1000
seed: 0
machine: machine_default
path:
  type: gcode                # `millctl run PART.ngc` puts the program here
  file: ../parts/circle_5mm.ngc
  origin_mm: [0, 0, 0]       # machine coordinates of the program's zero
limits:                      # the machine's limits along the path
  feed_mm_min: 120           # F above it is clipped (with a warning)
  rapid_mm_min: 120          # G0
  acceleration_mm_s2: 5
  jerk_mm_s3: 50
controller:
  type: hinf
  file: published_hinf       # the published Kx, Ky, Kz
  discretization: tustin
  reduce_above_rad_s: null
  anti_windup: false
disturbance: []
settle_s: 0.5
