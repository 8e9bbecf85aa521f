description: "Beyond the source: published H-infinity plus model-inverse feedforward"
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
  reduce_above_rad_s: null   # no reduction, as published
  anti_windup: false
  feedforward: {type: model_inverse}   # inverse axis model on position, velocity, acceleration
disturbance: []
