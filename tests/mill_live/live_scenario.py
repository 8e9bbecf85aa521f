"""A short cross-coupled scenario for the live-view tests (0.2 s of a 1 mm circle)."""

SCENARIO = """\
description: short live-view circle
rate_hz: 1000
seed: 3
duration_s: 0.2
path:
  type: inclined_circle
  diameter_mm: 1
  inclination_deg: 45
  axis: x
  start_mm: [0, 0, 0]
limits:
  feed_mm_s: 4
  acceleration_mm_s2: 40
  jerk_mm_s3: 800
controller:
  type: ccpid
  gain_unit: V/mm
  axes:
    x: {kp: 1.0, ki: 0.01, kd: 0.0005, n: 100}
    y: {kp: 1.5, ki: 0.01, kd: 0.0005, n: 100}
    z: {kp: 1.0, ki: 0.01, kd: 0.0005, n: 100}
  contour: {kp: 0.4, ki: 0.005, kd: 0.0005, n: 100}
gate:
  min_phase_margin_deg: 2.0
"""
