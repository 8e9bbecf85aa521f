# Mixed-sensitivity weights of the source (chapter 3), in the source's parametrisation
#   Ws = (s/M + w0)/(s + w0 A),  W2 = 1/max_control,  Wt = (w0_t/M + s)/(A s + w0_t)
# for an error in um and a command in V (w0, w0_t in rad/s).
# X uses A = 0.01 (not the stated 0.001): with it the published Kx is reproduced within
# 0.03 dB. Y uses w0 = 150 in Ws and 180 in Wt; the published Ky matches only at about
# 1.43 x gamma_opt. The published Kx and Kz sit at about 1.0015 x gamma_opt.
description: source weights (X corrected to A = 0.01), chapter 3
gamma_factor: 1.0015
axes:
  x: {A: 0.01, M: 2, w0: 160, max_control_v: 10}
  y: {A: 0.001, M: 2, w0: 150, w0_t: 180, max_control_v: 10, gamma_factor: 1.43}
  z: {A: 0.01, M: 2, w0: 120, max_control_v: 10, gamma_factor: 1.00152}
