description: "Chapter 2 verification experiment of axis X: closed-loop multisine"
# One axis excited at a time while the others hold, in closed loop with a low-gain holding
# law (the near-integrating axes drift open loop): see docs/user-guide.md, "From identification to
# controller". The machine's default encoder model (10 nm) applies.
rate_hz: 1000
seed: 0
machine: machine_default
path: {type: hold}
controller:
  type: excitation
  axis: x
  signal:
    kind: verification
    f_min_hz: 0.05            # period 20 s: lines down to 0.31 rad/s
    f_max_hz: 20
    lines: 16
    repetitions: 5            # averaged, as the source did
    transient_periods: 1      # discarded
    working_range_mm: 2       # predicted peak position stays within +-2 mm
    amplitude_scale: 0.7      # same lines, other amplitudes and phases
