description: "Beyond the source: CC-PID tuned by a stated rule"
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
  gain_unit: V/mm
  anti_windup: true
  axes:                      # by the rule (mill_control.tuning.tune_pid): crossover 150 rad/s,
    # PM >= 45 deg, GM >= 10 dB, N = 1000 rad/s, the largest integral the margins allow
    x: {kp: 1.296982200, ki: 541.9350746, kd: 0.01319299199, n: 1000}
    y: {kp: 17.88322275, ki: 875.9600741, kd: 0.2592256269, n: 1000}
    z: {kp: 166.4706832, ki: 49859.90505, kd: 1.656540579, n: 1000}
  contour: {kp: 1.0, ki: 20.0, kd: 0.0, n: 100}   # PI on the contour error (normal component)
disturbance: []
