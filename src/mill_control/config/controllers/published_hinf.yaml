# The three H-infinity mixed-sensitivity controllers published in the source thesis
# (chapter 3), as zero-pole-gain data in volts per micrometre of tracking error.
# Quadratic factors are written as their complex roots [re, im] (= re +- i im):
#   Ky: s^2 + 1.636 s + 8.185        -> [-0.818, 2.7415098030100125]
#   Kz: s^2 + 0.5597 s + 4.354       -> [-0.27985, 2.067772709342108]
#       s^2 + 2.957e4 s + 3.585e8    -> [-14785.0, 11828.092618846033]
# Kz's gain is 3.8912e5 (the source's garbled "2881.1 ... 3.8912e5" is not a product).
# Loaded by mill_control.hinf.load_controller_file, converted to V/m at load.
description: published H-infinity controllers Kx, Ky, Kz (thesis chapter 3)
input_unit: um
output_unit: V
axes:
  x:
    form: zpk
    zeros: [-1.6e4, -0.2173, -0.009474]
    poles: [-5.693e7, -5.266e4, -1.6, -0.0244]
    gain: 5.2563e5
  y:
    form: zpk
    zeros: [-1.8e5, -0.008028, [-0.818, 2.7415098030100125]]
    poles: [-1.773e5, -3.09e4, -420.1, -0.15, -0.02494]
    gain: 2881.1
  z:
    form: zpk
    zeros: [-1.2e4, -606.9, [-0.27985, 2.067772709342108]]
    poles: [-3.892e4, -15.38, -1.2, [-14785.0, 11828.092618846033]]
    gain: 3.8912e5
