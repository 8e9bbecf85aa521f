# Machine model: the three axes of the thesis micro-milling machine, identified from
# sum-of-sines experiments (chapter 2). Transfer functions from amplifier command (V) to
# encoder position (um), coefficients in descending powers of s. Converted to SI (m/V) at load.
description: thesis micro-milling machine, identified axis models (chapter 2)
axes:
  x:
    input_unit: V
    output_unit: um
    num: [5.693e4, 1389]
    den: [1, 0.2268, 0.002058]
    command_limit_v: 10
    encoder_resolution_nm: 10
    travel_min_mm: -25
    travel_max_mm: 25
  y:
    input_unit: V
    output_unit: um
    num: [5.48e5, 1.367e4]
    den: [1, 1.644, 8.198, 0.06571]
    command_limit_v: 10
    encoder_resolution_nm: 10
    travel_min_mm: -25
    travel_max_mm: 25
  z:
    input_unit: V
    output_unit: um
    num: [3.556e5, 5.468e6]
    den: [1, 607.5, 344, 2643]
    command_limit_v: 10
    encoder_resolution_nm: 10
    travel_min_mm: -15
    travel_max_mm: 15
