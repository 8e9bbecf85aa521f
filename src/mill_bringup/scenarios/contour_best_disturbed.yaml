description: "Beyond the source: the best controller under the 100 um, 75 rad/s disturbance on every axis"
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
    frequency_rad_s: 75      # the spindle-synchronous disturbance (known here)
    harmonics: {x: [0, 1], y: [0, 1], z: [0, 1]}   # 0: integral action
    convergence: 0.05
    integral_convergence: 0.01
    saturation_gradient: 30
  contour:                   # Z cannot cancel 100 um at 75 rad/s within 10 V: X and Y turn
    type: internal_model     # its residual into a lag along the path (reference shift)
    harmonics: [1, 3]
    convergence: 0.01
    axes: [x, y]
gate:
  min_modulus_margin: 0.5
disturbance:
  - type: sinusoid           # 100 um at 75 rad/s added to every axis after the plant
    amplitude_um: 100
    frequency_rad_s: 75
    phase_deg: 0
    axes: [x, y, z]
