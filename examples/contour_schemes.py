"""The contour error of the main schemes over time, nominal and disturbed (README figure).

    .venv/bin/python examples/contour_schemes.py [--out docs/contour_error_schemes.png]

Runs the scenarios offline (about 20 s) and plots |Ec| (um, log scale) against time: the
published H-infinity loops as in the source, with the model-inverse feedforward, the CC-PID
tuned by rule, the cross-coupled H-infinity loops and contour_best.
"""

from __future__ import annotations

import os

# One BLAS thread unless the environment sets a count (before numpy loads OpenBLAS): the
# printed figures then do not depend on the machine's core count (CONTRIBUTING.md:
# "Golden figures").
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
from pathlib import Path

import numpy as np

from mill_sim.offline import simulate
from mill_sim.scenario import load_scenario

SCHEMES = [("thesis_hinf", "H-inf (published)"), ("thesis_hinf_ff", "H-inf + feedforward"),
           ("thesis_ccpid_tuned", "CC-PID tuned by rule"),
           ("thesis_hinf_cc", "H-inf + cross-coupling"), ("contour_best", "contour_best")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" /
                                         "contour_error_schemes.png"))
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(11, 8), sharex=True)
    for ax, suffix, title in ((axes[0], "", "nominal"),
                              (axes[1], "_disturbed", "100 um at 75 rad/s on every axis")):
        for i, (name, label) in enumerate(SCHEMES):
            run = simulate(load_scenario(name + suffix)).to_run_data()
            t = (run.stamps_ns - run.stamps_ns[0]) * 1e-9
            ec = run.contour_magnitude * 1e6
            rms = float(np.sqrt(np.mean(ec ** 2)))
            ax.semilogy(t, np.maximum(ec, 1e-4), lw=0.6, color=f"C{i}",
                        label=f"{label}: RMS {rms:.3g} um")
        ax.set_ylabel("|Ec| [um]")
        ax.set_title(f"contour error, {title}")
        ax.set_ylim(1e-4, 1e3)
        ax.legend(fontsize=8, loc="upper right", ncol=2)
        ax.grid(True, which="major", alpha=0.3)
    axes[1].set_xlabel("time [s]")
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
