description: "Beyond the source: the adaptive internal model on a 100 um disturbance at 60 rad/s that the controller is not told (it starts at 75 rad/s)"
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
  file: published_hinf       # the published Kx, Ky, Kz: the feedback core of every axis
  discretization: tustin
  anti_windup: true          # conditioning of K and the integrators, gradient for resonators
  feedforward: {type: model_inverse}
  internal_model:            # plug-in u = K (1 + R) e, see mill_control.internal_model
    frequency_rad_s: 75      # the initial guess: the disturbance is at 60 rad/s
    adaptive: {min_frequency_rad_s: 40, max_frequency_rad_s: 150}   # tracked online
    harmonics: {x: [0, 1], y: [0, 1], z: [0, 1]}   # 0: integral action
    convergence: 0.05
    integral_convergence: 0.01
    saturation_gradient: 30
gate:
  min_modulus_margin: 0.5
disturbance:
  - type: sinusoid           # 100 um at 60 rad/s added to every axis after the plant
    amplitude_um: 100
    frequency_rad_s: 60      # not told to the controller
    phase_deg: 0
    axes: [x, y, z]
