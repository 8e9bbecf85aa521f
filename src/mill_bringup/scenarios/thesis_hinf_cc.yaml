description: "Beyond the source: cross-coupled robust control (published H-infinity loops + a PI cross-coupling on the contour error)"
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
  type: hinf
  file: published_hinf       # the published Kx, Ky, Kz (zero-pole-gain, V per um)
  discretization: tustin
  anti_windup: true
  contour:                   # the source's future work: cross-coupling on the robust loops
    type: pid
    gain_unit: V/mm
    kp: 1.0
    ki: 20.0
    kd: 0.0
    n: 100
disturbance: []
