"""A stated tuning rule for the axis PIDs (the fair CC-PID of the benchmark).

Rule, per axis, on the sampled loop (plant by exact ZOH, the PID as `mill_control.pid` runs
it, both at the control rate):
- gain crossover at `crossover_rad_s` (default 150 rad/s, the published H-infinity loops'
  120-160 rad/s), phase margin >= `min_phase_margin_deg` (45), gain margin >= `min_gain_
  margin_db` (10 dB), derivative filter N fixed (`n_rad_s`);
- among the (ki, kd) that meet it, the largest integral gain ki: for each kd on a grid, ki
  by bisection, kp solved in closed form so that |L(j wc)| = 1.
The margins are the gate's (`mill_control.margins.loop_margins`), so what the rule accepts the
gate accepts. Gains in SI (V/m, V/(m s), V s/m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mill_common.lti import ModalSystem
from mill_control.margins import LoopMargins, loop_margins
from mill_control.pid import PidGains, pid_system

__all__ = ["PidRule", "tune_pid", "pid_loop_margins"]


@dataclass(frozen=True)
class PidRule:
    crossover_rad_s: float = 150.0
    min_phase_margin_deg: float = 45.0
    min_gain_margin_db: float = 10.0
    n_rad_s: float = 1000.0


def pid_loop_margins(plant_d: ModalSystem, gains: PidGains) -> LoopMargins:
    """The gate's margins of the sampled PID loop."""
    dt = float(plant_d.dt)  # type: ignore[arg-type]
    c = pid_system(gains, dt)
    poles = np.concatenate([plant_d.poles(), c.poles()])
    return loop_margins(lambda w: c.freqresp(w) * plant_d.freqresp(w), dt, poles)


def _kp_for_crossover(plant_d: ModalSystem, ki: float, kd: float, rule: PidRule) -> float | None:
    """kp >= 0 with |C G| = 1 at the crossover, for the given ki, kd (None: impossible)."""
    dt = float(plant_d.dt)  # type: ignore[arg-type]
    w = np.array([rule.crossover_rad_s])
    g = abs(complex(plant_d.freqresp(w)[0]))
    a = complex(pid_system(PidGains(0.0, ki, kd, rule.n_rad_s), dt).freqresp(w)[0])
    disc = 1.0 / g ** 2 - a.imag ** 2
    if disc < 0:
        return None
    kp = -a.real + math.sqrt(disc)
    return kp if kp >= 0 else None


def _meets(plant_d: ModalSystem, gains: PidGains, rule: PidRule) -> bool:
    m = pid_loop_margins(plant_d, gains)
    return (m.phase_margin_deg >= rule.min_phase_margin_deg
            and abs(m.gain_margin_db) >= rule.min_gain_margin_db
            and math.isclose(m.crossover_rad_s, rule.crossover_rad_s, rel_tol=1e-3))


def _gains(plant_d: ModalSystem, ki: float, kd: float, rule: PidRule) -> PidGains | None:
    kp = _kp_for_crossover(plant_d, ki, kd, rule)
    return None if kp is None else PidGains(kp, ki, kd, rule.n_rad_s)


def tune_pid(plant_d: ModalSystem, rule: PidRule | None = None,
             kd_grid: np.ndarray | None = None) -> PidGains:
    """The PID of the rule for one discrete axis plant (m/V); ValueError if none meets it."""
    rule = rule or PidRule()
    w = np.array([rule.crossover_rad_s])
    g = abs(complex(plant_d.freqresp(w)[0]))
    k_scale = 1.0 / g  # V/m that puts |L| = 1 at the crossover with a P law
    if kd_grid is None:
        kd_grid = np.concatenate([[0.0], np.geomspace(1e-4, 0.1, 31)]) * k_scale
    best: PidGains | None = None
    for kd in kd_grid:
        lo = _gains(plant_d, 0.0, float(kd), rule)
        if lo is None or not _meets(plant_d, lo, rule):
            continue
        ki_lo, ki_hi = 0.0, k_scale * rule.crossover_rad_s
        hi = _gains(plant_d, ki_hi, float(kd), rule)
        while hi is not None and _meets(plant_d, hi, rule) and ki_hi < 1e3 * k_scale * 150:
            ki_lo, ki_hi = ki_hi, 2.0 * ki_hi
            hi = _gains(plant_d, ki_hi, float(kd), rule)
        for _ in range(30):
            mid = 0.5 * (ki_lo + ki_hi)
            gm = _gains(plant_d, mid, float(kd), rule)
            if gm is not None and _meets(plant_d, gm, rule):
                ki_lo = mid
            else:
                ki_hi = mid
        cand = _gains(plant_d, ki_lo, float(kd), rule)
        if cand is not None and (best is None or cand.ki > best.ki):
            best = cand
    if best is None:
        raise ValueError("tune_pid: no PID meets the rule on this plant")
    return best
