"""H-infinity synthesis of the machine's axes into a controller file (behind `millctl synth`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["synthesize_axes", "result_doc"]


def synthesize_axes(model, weights_name: str, axes: list[str], out: Path,
                    gamma_factor: float | None = None, time_limit_s: float = 60.0,
                    rate_hz: float = 1000.0) -> dict[str, Any]:
    """Synthesise, verify and gate each axis; write the controller file; return the figures."""
    from mill_common.config import ConfigError
    from mill_common.console import log
    from mill_control.gate import check_axis, enforce
    from mill_control.hinf import LtiAxisController
    from mill_control.synthesis import synthesize, write_controller_file
    from mill_control.weights_file import load_weights_file

    weights = load_weights_file(weights_name)
    results, doc = {}, {}
    for a in axes:
        if a not in weights:
            raise ConfigError(f"weights file has no axis {a}")
        w = weights[a]
        gf = gamma_factor if gamma_factor is not None else w.gamma_factor
        ax = model.axes[a]
        num_um = [c * 1e6 for c in ax.num]  # m/V -> um/V: the weights are defined for um
        log(f"synth {a}: gamma factor {gf:g}, time limit {time_limit_s:g} s")
        r = synthesize(num_um, ax.den, w.weights, gamma_factor=gf, time_limit_s=time_limit_s)
        ctrl = LtiAxisController(r.controller_si, rate_hz, limit_v=ax.command_limit_v)
        gate = enforce(check_axis(ax.discrete(rate_hz), ctrl.discrete, axis=a))
        fig = gate.axes[a]
        log(f"synth {a}: gamma_opt {r.gamma_opt:.6g}, gamma {r.gamma:.6g}, achieved "
            f"{r.achieved_norm:.6g} (grid), order {r.controller.order}, {r.elapsed_s:.2f} s; "
            f"gate at {rate_hz:g} Hz: PM {fig.phase_margin_deg:.1f} deg, "
            f"GM {fig.gain_margin_db:.1f} dB, crossover {fig.crossover_rad_s:.4g} rad/s")
        for warning in gate.warnings:
            log(f"gate warning: {warning}")
        results[a] = r
        doc[a] = result_doc(r, fig)
    write_controller_file(results, out, description=f"synthesised from {weights_name} for "
                          f"{model.source}")
    log(f"controller file written: {out}")
    return doc


def result_doc(r: Any, fig: Any) -> dict[str, Any]:
    from mill_common.console import root_pairs as _pairs

    """The JSON keys of one axis in `millctl synth --json` (roots in rad/s)."""
    return {
        "gamma_opt": r.gamma_opt, "gamma": r.gamma, "achieved_norm": r.achieved_norm,
        "order": r.controller.order, "elapsed_s": r.elapsed_s,
        "zeros": _pairs(r.zeros), "poles": _pairs(r.poles), "gain_v_per_um": r.gain,
        "phase_margin_deg": fig.phase_margin_deg, "gain_margin_db": fig.gain_margin_db,
        "crossover_rad_s": fig.crossover_rad_s,
    }
