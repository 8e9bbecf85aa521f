"""Report pages of bags (matplotlib, Agg; imported only when a page is drawn).

- `page.write_page`: one page per bag, `plots/<scenario>.png` and `.svg`: the path in its
  own plane with the normal error magnified by a stated factor, for the measured (encoder,
  /joint_states) and the true (/mill/true_position) position; tracking errors and commands
  per axis vs time as min/max envelopes per pixel column, with the amplifier limits and the
  saturated share; the contour errors; the error spectra with the scenario's disturbance
  tones marked; the run's and the part's figures.
- `compare.write_compare`: several bags on one page: errors and spectra overlaid, a table of
  the RMS figures.
"""
