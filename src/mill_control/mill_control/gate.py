"""The stability gate: refuse a discrete controller whose closed loop is unstable or fragile.

Every loop is unity negative feedback, e = r - y, u = K e, with the plant discretised by
exact ZOH and the controller discrete at the same period dt. Checks:

- closed-loop poles from the dense state-space interconnection (balanced before the
  eigenvalue solve; never from polynomials): all strictly inside `max_pole_radius`;
- gain and phase margins of the loop transfer on a dense log grid up to Nyquist, the
  crossings refined by root finding (`mill_control.margins`); for the MIMO cross-coupled
  loop, loop-at-a-time margins at each plant input (l_i = 1/S_ii - 1, S = (I + K G)^-1);
- warnings for nearly undamped discrete modes of the controller or the closed loop
  (|z| > warn_radius and damping ratio of ln(z)/dt below warn_damping), such as the pole
  that Tustin puts at z = -0.99993 for the published Kx at 1 kHz.

Units: plants in m/V, controllers in V/m (any consistent pair works), frequencies rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from mill_common.config import Section
from mill_common.lti import SS, ModalSystem, block_diag_ss, eig_balanced, feedback_a, freqresp_ss
from mill_control.margins import loop_margins, margin_grid

__all__ = [
    "AxisFigures",
    "GateError",
    "GateReport",
    "GateThresholds",
    "parse_gate_thresholds",
    "check_axis",
    "check_cross_coupled",
    "closed_loop_radius",
    "coupled_controllers",
    "enforce",
]

_DT_RTOL = 1e-9  # a discrete system's dt must equal the gate's dt to this (relative)
_IMAG_ATOL = 1e-12  # |Im z| below this: z lies on the real axis (z is dimensionless)
_SAME_POLE_RTOL = 1e-12  # first-order blocks with poles this close (relative) are merged
_RANK_RTOL = 1e-12  # singular values below this * the largest do not count (residue rank)


class GateError(ValueError):
    """A controller was refused by the stability gate (one-line message)."""


@dataclass(frozen=True)
class GateThresholds:
    """Acceptance thresholds.

    max_pole_radius: closed-loop discrete poles must satisfy |z| < max_pole_radius. The
    default 1 - 1e-9 is deliberately close to 1: the H-infinity controllers cancel the
    plants' slowest poles (-0.008 rad/s for Y), which therefore stay in the closed loop at
    |z| = exp(-0.008 dt) = 0.999992 at 1 kHz (0.9999992 at 10 kHz), so a radius like
    0.99999 would refuse a correct design. 1e-9 is far above the eigenvalue rounding error
    (~1e-13 here) and means a decay rate below 1e-9/dt (1e-6 rad/s at 1 kHz), which is
    indistinguishable from marginal stability; fragility is judged by the margins instead.
    min_gain_margin_db, min_phase_margin_deg: required stability margins.
    min_modulus_margin: required smallest distance of the loop to -1 (min |1 + L|; 0 = not
    checked, the default, so the as-published loops keep their reports).
    warn_radius, warn_damping: warn on modes with |z| > warn_radius whose damping ratio
    (of s = ln(z)/dt) is below warn_damping (nearly undamped, e.g. near z = -1).
    """

    max_pole_radius: float = 1.0 - 1e-9
    min_gain_margin_db: float = 6.0
    min_phase_margin_deg: float = 30.0
    min_modulus_margin: float = 0.0
    warn_radius: float = 0.999
    warn_damping: float = 0.05


def parse_gate_thresholds(sec: Section) -> GateThresholds:
    """A scenario's `gate:` section: optional overrides of the thresholds; ConfigError if
    invalid."""
    d = GateThresholds()
    th = GateThresholds(
        max_pole_radius=sec.number("max_pole_radius", d.max_pole_radius, positive=True, max=1.0),
        min_gain_margin_db=sec.number("min_gain_margin_db", d.min_gain_margin_db, min=0.0),
        min_phase_margin_deg=sec.number("min_phase_margin_deg", d.min_phase_margin_deg, min=0.0),
        min_modulus_margin=sec.number("min_modulus_margin", d.min_modulus_margin, min=0.0),
    )
    sec.finish()
    return th


@dataclass
class AxisFigures:
    """Per-axis loop figures: pole radius (closed loop; worst MIMO radius for the
    cross-coupled check), gain margin dB (inf if no phase crossover; negative = a gain
    reduction margin), phase margin deg (inf if no gain crossover), crossover rad/s (of the
    crossing that sets the phase margin), modulus margin min |1 + L| (1 / peak |S|)."""

    pole_radius: float
    gain_margin_db: float
    phase_margin_deg: float
    crossover_rad_s: float
    phase_crossover_rad_s: float = math.nan
    modulus_margin: float = math.inf


@dataclass
class GateReport:
    """Outcome of a gate check."""

    ok: bool
    dt: float
    axes: dict[str, AxisFigures] = field(default_factory=dict)
    reasons: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    pole_radius: float = 0.0

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.dt

    def summary(self) -> str:
        """One line per axis, then one per refusal reason and warning."""
        lines = []
        for ax, f in self.axes.items():
            lines.append(
                f"axis {ax}: {'ok' if self.ok else 'REFUSED'} at {self.rate_hz:g} Hz, "
                f"pole radius {f.pole_radius:.9f}, GM {f.gain_margin_db:.1f} dB, "
                f"PM {f.phase_margin_deg:.1f} deg, crossover {f.crossover_rad_s:.4g} rad/s, "
                f"modulus margin {f.modulus_margin:.3f}")
        lines += [f"refused: {r}" for r in self.reasons]
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def enforce(report: GateReport) -> GateReport:
    """Raise GateError (one line) if the report refuses; return it otherwise."""
    if not report.ok:
        more = f" (+{len(report.reasons) - 1} more)" if len(report.reasons) > 1 else ""
        raise GateError(f"gate refused {report.reasons[0]}{more}")
    return report


# --------------------------------------------------------------------------------------
# state-space plumbing (the dense helpers live in mill_common.lti)
# --------------------------------------------------------------------------------------
def _check_discrete(sys_: ModalSystem, dt: float, what: str) -> None:
    if sys_.dt is None:
        raise ValueError(f"{what} must be discrete (discretise at dt = {dt} s)")
    if not math.isclose(sys_.dt, dt, rel_tol=_DT_RTOL):
        raise ValueError(f"{what} has dt {sys_.dt} s, expected {dt} s")


def _damping(z: complex, dt: float) -> float:
    if z == 0:
        return 1.0
    s = complex(math.log(abs(z)), math.atan2(z.imag, z.real)) / dt
    return -s.real / abs(s) if abs(s) > 0 else 1.0  # z = 1: an integrator, not oscillatory


def _mode_warnings(poles: np.ndarray, dt: float, th: GateThresholds, what: str) -> list[str]:
    out = []
    for z in poles:
        if z.imag < -_IMAG_ATOL:  # report a conjugate pair once
            continue
        if abs(z) > th.warn_radius and _damping(complex(z), dt) < th.warn_damping:
            out.append(f"{what} has a nearly undamped mode at z = {_zstr(z)} "
                       f"(|z| = {abs(z):.6f}, damping {_damping(complex(z), dt):.2g})")
    return out


def _zstr(z: complex) -> str:
    return f"{z.real:.6g}" if abs(z.imag) < _IMAG_ATOL else f"{z.real:.6g}{z.imag:+.6g}j"


def _margins(loop: Callable[[np.ndarray], np.ndarray], dt: float,
             poles: np.ndarray | None = None) -> tuple[float, float, float, float, float]:
    """(GM dB, PM deg, gain crossover rad/s, phase crossover rad/s, modulus margin)."""
    m = loop_margins(loop, dt, poles)
    return (m.gain_margin_db, m.phase_margin_deg, m.crossover_rad_s,
            m.phase_crossover_rad_s, m.modulus_margin)


def _judge(report: GateReport, ax: str, fig: AxisFigures, th: GateThresholds) -> None:
    at = f"axis {ax} at {report.rate_hz:g} Hz"
    if not fig.pole_radius < th.max_pole_radius:
        kind = "unstable" if fig.pole_radius >= 1.0 else "marginal"
        report.reasons.append(f"{at}: closed-loop pole radius {fig.pole_radius:.6g} >= "
                              f"{th.max_pole_radius:.10g} ({kind})")
        return  # margins of an unstable loop mean nothing
    _judge_margins(report, at, fig, th)


def _judge_margins(report: GateReport, at: str, fig: AxisFigures, th: GateThresholds) -> None:
    """Refusal reasons for margins below the thresholds."""
    if abs(fig.gain_margin_db) < th.min_gain_margin_db:
        report.reasons.append(f"{at}: gain margin {fig.gain_margin_db:.2f} dB < "
                              f"{th.min_gain_margin_db:g} dB")
    if fig.phase_margin_deg < th.min_phase_margin_deg:
        report.reasons.append(f"{at}: phase margin {fig.phase_margin_deg:.1f} deg < "
                              f"{th.min_phase_margin_deg:g} deg")
    if fig.modulus_margin < th.min_modulus_margin:
        report.reasons.append(f"{at}: modulus margin {fig.modulus_margin:.3f} < "
                              f"{th.min_modulus_margin:g}")


# --------------------------------------------------------------------------------------
# public checks
# --------------------------------------------------------------------------------------
def check_axis(plant_d: ModalSystem, controller_d: ModalSystem,
               thresholds: GateThresholds | None = None, axis: str = "?") -> GateReport:
    """Gate one axis: discrete plant (exact ZOH, m/V) with discrete controller (V/m)."""
    th = thresholds or GateThresholds()
    dt = controller_d.dt if controller_d.dt is not None else math.nan
    _check_discrete(controller_d, dt, "controller")
    _check_discrete(plant_d, dt, "plant")
    plant, ctrl = plant_d.to_ss(), controller_d.to_ss()
    poles = eig_balanced(feedback_a(plant, ctrl))
    radius = float(np.max(np.abs(poles), initial=0.0))

    def loop(w: np.ndarray) -> np.ndarray:
        return freqresp_ss(ctrl, w, dt)[:, 0, 0] * freqresp_ss(plant, w, dt)[:, 0, 0]

    gm, pm, wc, wp, mm = _margins(loop, dt, np.concatenate([plant_d.poles(),
                                                            controller_d.poles()]))
    fig = AxisFigures(radius, gm, pm, wc, wp, mm)
    report = GateReport(ok=True, dt=dt, axes={axis: fig}, pole_radius=radius)
    _judge(report, axis, fig, th)
    report.warnings += _mode_warnings(controller_d.poles(), dt, th, f"axis {axis} controller")
    if radius < 1.0:
        report.warnings += _mode_warnings(poles, dt, th, f"axis {axis} closed loop")
    report.ok = not report.reasons
    return report


def check_cross_coupled(plants: Mapping[str, ModalSystem],
                        axis_controllers: Mapping[str, ModalSystem],
                        cc_controller: ModalSystem | Mapping[str, ModalSystem],
                        tangents: np.ndarray,
                        thresholds: GateThresholds | None = None,
                        reference: bool = False) -> GateReport:
    """Gate the 3-axis loop u = K_axis e + K_cc (I - t t^T) e for each tangent sample
    (`reference=True`: u = K_axis (e + K_cc (I - t t^T) e), the CC output shifts the axes'
    references).

    plants, axis_controllers: discrete, keyed 'x', 'y', 'z' (all three); cc_controller:
    the SISO contour law applied to each component of the contour-error vector, or one law
    per component (keyed by axis); tangents: (M, 3) path directions (normalised here).
    Reports the worst closed-loop pole radius over the samples and, per axis, the worst
    loop-at-a-time margins.
    """
    if isinstance(cc_controller, Mapping) or reference:
        laws = (cc_controller if isinstance(cc_controller, Mapping)
                else {ax: cc_controller for ax in ("x", "y", "z")})
        return _check_general_cc(plants, axis_controllers, laws, tangents,
                                 thresholds or GateThresholds(), reference)
    th = thresholds or GateThresholds()
    axes = ("x", "y", "z")
    for ax in axes:
        if ax not in plants or ax not in axis_controllers:
            raise ValueError(f"cross-coupled check needs plants and controllers for x, y, z "
                             f"(axis {ax} missing)")
    dt = cc_controller.dt if cc_controller.dt is not None else math.nan
    _check_discrete(cc_controller, dt, "contour controller")
    for ax in axes:
        _check_discrete(plants[ax], dt, f"plant {ax}")
        _check_discrete(axis_controllers[ax], dt, f"controller {ax}")
    t = _unit_tangents(tangents)

    plant = block_diag_ss([plants[ax].to_ss() for ax in axes])
    all_poles = np.concatenate([sys_.poles() for sys_ in
                                [*(plants[ax] for ax in axes),
                                 *(axis_controllers[ax] for ax in axes), cc_controller]])
    grid = margin_grid(dt, all_poles)
    worst = {ax: AxisFigures(0.0, math.inf, math.inf, math.nan) for ax in axes}
    radius = 0.0

    def siso(sys_: ModalSystem, w: np.ndarray) -> np.ndarray:
        return freqresp_ss(sys_.to_ss(), w, dt)[:, 0, 0]

    base = {  # responses on the grid, reused for every tangent sample
        "g": np.stack([siso(plants[ax], grid) for ax in axes], axis=1),
        "k": np.stack([siso(axis_controllers[ax], grid) for ax in axes], axis=1),
        "c": siso(cc_controller, grid),
    }
    for tv in t:
        pm_ = np.eye(3) - np.outer(tv, tv)
        ctrl = _mimo_controller(axis_controllers, cc_controller, tv)
        poles = eig_balanced(feedback_a(plant, ctrl))
        radius = max(radius, float(np.max(np.abs(poles), initial=0.0)))

        def loops(w: np.ndarray, pm_=pm_, on_grid: bool = False) -> np.ndarray:
            if on_grid:
                g, k, c = base["g"], base["k"], base["c"]
            else:
                g = np.stack([siso(plants[ax], w) for ax in axes], axis=1)
                k = np.stack([siso(axis_controllers[ax], w) for ax in axes], axis=1)
                c = siso(cc_controller, w)
            kmat = k[:, :, None] * np.eye(3)[None] + c[:, None, None] * pm_[None]
            lmat = kmat * g[:, None, :]  # K G (G diagonal): column j scaled by g_j
            s = np.linalg.inv(np.eye(3)[None] + lmat)
            return 1.0 / np.diagonal(s, axis1=1, axis2=2) - 1.0  # (len(w), 3)

        _update_worst(worst, loops(grid, on_grid=True), loops, grid, dt, all_poles)
    report = _cc_report(worst, radius, dt, th, "cross-coupled")
    for ax in axes:
        report.warnings += _mode_warnings(axis_controllers[ax].poles(), dt, th,
                                          f"axis {ax} controller")
    report.warnings += _mode_warnings(cc_controller.poles(), dt, th, "contour controller")
    report.ok = not report.reasons
    return report


def _unit_tangents(tangents: np.ndarray) -> np.ndarray:
    t = np.atleast_2d(np.asarray(tangents, float))
    if t.ndim != 2 or t.shape[1] != 3 or len(t) == 0:
        raise ValueError(f"tangents must be an (M, 3) array, got shape {t.shape}")
    nrm = np.linalg.norm(t, axis=1)
    if not np.all(np.isfinite(nrm)) or np.any(nrm == 0):
        raise ValueError("tangents must be finite and non-zero")
    return t / nrm[:, None]


def _check_general_cc(plants: Mapping[str, ModalSystem],
                      axis_controllers: Mapping[str, ModalSystem],
                      laws: Mapping[str, ModalSystem], tangents: np.ndarray,
                      th: GateThresholds, reference: bool) -> GateReport:
    """check_cross_coupled for per-component CC laws or a reference-shift CC."""
    axes = ("x", "y", "z")
    dt = float(axis_controllers["x"].dt)  # type: ignore[arg-type]
    for ax in axes:
        _check_discrete(plants[ax], dt, f"plant {ax}")
        _check_discrete(axis_controllers[ax], dt, f"controller {ax}")
        _check_discrete(laws[ax], dt, f"contour law {ax}")
    t = _unit_tangents(tangents)
    plant = block_diag_ss([plants[ax].to_ss() for ax in axes])
    kdiag = block_diag_ss([axis_controllers[ax].to_ss() for ax in axes])
    all_poles = np.concatenate([sys_.poles() for sys_ in
                                [*(plants[ax] for ax in axes),
                                 *(axis_controllers[ax] for ax in axes),
                                 *(laws[ax] for ax in axes)]])
    grid = margin_grid(dt, all_poles)

    def siso3(systems: Mapping[str, ModalSystem], w: np.ndarray) -> np.ndarray:
        return np.stack([systems[ax].freqresp(w) for ax in axes], axis=1)

    base = (siso3(plants, grid), siso3(axis_controllers, grid), siso3(laws, grid))
    worst = {ax: AxisFigures(0.0, math.inf, math.inf, math.nan) for ax in axes}
    radius = 0.0
    for tv in t:
        proj = np.eye(3) - np.outer(tv, tv)
        ctrl = _general_cc_controller(kdiag, laws, proj, reference)
        poles = eig_balanced(feedback_a(plant, ctrl))
        radius = max(radius, float(np.max(np.abs(poles), initial=0.0)))

        def loops(w: np.ndarray, proj=proj) -> np.ndarray:
            g, k, c = base if (len(w) == len(grid) and np.array_equal(w, grid)) else (
                siso3(plants, w), siso3(axis_controllers, w), siso3(laws, w))
            cp = c[:, :, None] * proj[None]  # diag(c) P
            kd = k[:, :, None] * np.eye(3)[None]
            kmat = kd @ (np.eye(3)[None] + cp) if reference else kd + cp
            s = np.linalg.inv(np.eye(3)[None] + kmat * g[:, None, :])
            return 1.0 / np.diagonal(s, axis1=1, axis2=2) - 1.0

        _update_worst(worst, loops(grid), loops, grid, dt, all_poles)
    report = _cc_report(worst, radius, dt, th,
                        "reference-shift cross-coupled" if reference else "cross-coupled")
    report.ok = not report.reasons
    return report


def _update_worst(worst: dict[str, AxisFigures], on_grid: np.ndarray,
                  loops: Callable[[np.ndarray], np.ndarray], grid: np.ndarray, dt: float,
                  poles: np.ndarray) -> None:
    """Fold one tangent sample's loop-at-a-time margins into the per-axis worst figures."""
    for i, ax in enumerate(("x", "y", "z")):
        def li(w: np.ndarray, i=i) -> np.ndarray:
            if len(w) == len(grid) and np.array_equal(w, grid):
                return on_grid[:, i]
            return loops(w)[:, i]

        gm, pm, wc, wp, mm = _margins(li, dt, poles)
        f = worst[ax]
        f.modulus_margin = min(f.modulus_margin, mm)
        if abs(gm) < abs(f.gain_margin_db):
            f.gain_margin_db, f.phase_crossover_rad_s = gm, wp
        if pm < f.phase_margin_deg:
            f.phase_margin_deg, f.crossover_rad_s = pm, wc
        elif math.isnan(f.crossover_rad_s):
            f.crossover_rad_s = wc


def _cc_report(worst: dict[str, AxisFigures], radius: float, dt: float, th: GateThresholds,
               what: str) -> GateReport:
    """The report of a 3-axis check: worst radius and per-axis worst margins judged."""
    report = GateReport(ok=True, dt=dt, pole_radius=radius)
    for ax, f in worst.items():
        f.pole_radius = radius
        report.axes[ax] = f
    if not radius < th.max_pole_radius:
        kind = "unstable" if radius >= 1.0 else "marginal"
        report.reasons.append(
            f"{what} loop at {report.rate_hz:g} Hz: closed-loop pole radius "
            f"{radius:.6g} >= {th.max_pole_radius:.10g} ({kind}) for some path direction")
    else:
        for ax, f in worst.items():
            _judge_margins(report, f"axis {ax} ({what}) at {report.rate_hz:g} Hz", f, th)
    return report


def _general_cc_controller(kdiag: SS, laws: Mapping[str, ModalSystem], proj: np.ndarray,
                           reference: bool) -> SS:
    """Dense 3x3 controller e -> u: diag K with per-component CC laws C on P e (P the
    normal-plane projection), u = K e + C P e, or (`reference`) u = K (I + C P) e."""
    ccs = []
    for i, ax in enumerate(("x", "y", "z")):  # states of law i read row i of P
        a, b, c, d = laws[ax].to_ss()
        ccs.append((a, b @ proj[i:i + 1], np.eye(3)[:, i:i + 1] @ c,
                    d[0, 0] * np.eye(3)[:, i:i + 1] @ proj[i:i + 1]))
    ac = block_diag_ss([(x[0], x[1], x[2], np.zeros((0, 0))) for x in ccs])[0]
    bc = np.vstack([x[1] for x in ccs]) if ac.size else np.zeros((0, 3))
    cc_ = np.hstack([x[2] for x in ccs]) if ac.size else np.zeros((3, 0))
    dc = sum(x[3] for x in ccs)
    ak, bk, ck, dk = kdiag
    if reference:  # series of the shifted error and diag K
        dref = np.eye(3) + dc
        n1, n2 = ac.shape[0], ak.shape[0]
        return (np.block([[ac, np.zeros((n1, n2))], [bk @ cc_, ak]]),
                np.vstack([bc, bk @ dref]), np.hstack([dk @ cc_, ck]), dk @ dref)
    a = block_diag_ss([(ak, bk, ck, dk), (ac, bc, cc_, dc)])[0]
    return a, np.vstack([bk, bc]), np.hstack([ck, cc_]), dk + dc


def coupled_controllers(axis_controllers: Mapping[str, ModalSystem],
                        cc_laws: Mapping[str, ModalSystem] | ModalSystem,
                        tangents: np.ndarray | None = None, reference: bool = False
                        ) -> list[SS]:
    """The dense 3x3 controller (e -> u) of the coupled loop on each tangent sample, as
    `closed_loop_radius` checks it; it does not depend on the plant, so a Monte Carlo over
    plants builds it once and passes it as `controllers`."""
    axes = ("x", "y", "z")
    laws = cc_laws if isinstance(cc_laws, Mapping) else {a: cc_laws for a in axes}
    kdiag = block_diag_ss([axis_controllers[a].to_ss() for a in axes])
    out = []
    for tv in _unit_tangents(tangents if tangents is not None else np.eye(3)[:1]):
        if isinstance(cc_laws, ModalSystem) and not reference:
            # one law on every component: the merged realisation (no hidden modes at z = 1)
            out.append(_mimo_controller(axis_controllers, cc_laws, tv))
        else:
            out.append(_general_cc_controller(kdiag, laws, np.eye(3) - np.outer(tv, tv),
                                              reference))
    return out


def closed_loop_radius(plants: Mapping[str, ModalSystem],
                       axis_controllers: Mapping[str, ModalSystem],
                       cc_laws: Mapping[str, ModalSystem] | ModalSystem | None = None,
                       tangents: np.ndarray | None = None, reference: bool = False,
                       controllers: Sequence[SS] | None = None) -> float:
    """The largest closed-loop pole radius of the 3-axis loop (stability only, no margins:
    for Monte Carlo over plants). Without CC laws the axes are checked one by one; with
    them, the coupled loop on each tangent sample (`controllers`: those loops' controllers
    from `coupled_controllers`, if already built)."""
    axes = ("x", "y", "z")
    if cc_laws is None:
        return max(float(np.max(np.abs(eig_balanced(feedback_a(plants[a].to_ss(),
                                                                axis_controllers[a].to_ss()))),
                                initial=0.0)) for a in axes)
    if controllers is None:
        controllers = coupled_controllers(axis_controllers, cc_laws, tangents, reference)
    plant = block_diag_ss([plants[a].to_ss() for a in axes])
    radius = 0.0
    for ctrl in controllers:
        radius = max(radius, float(np.max(np.abs(eig_balanced(feedback_a(plant, ctrl))),
                                          initial=0.0)))
    return radius


def _mimo_controller(axis_controllers: Mapping[str, ModalSystem], cc: ModalSystem,
                     tangent: np.ndarray) -> SS:
    """Minimal-ish dense realisation of e -> u = diag(K_axis) e + K_cc (I - t t^T) e.

    K_cc (I - t t^T) = N K_cc N^T, N (3x2) an orthonormal basis of the normal plane, so two
    copies of K_cc suffice (a third, tangential copy is uncontrollable for a frozen
    tangent). First-order modes with the same pole in several laws (the integrators at
    z = 1 and the derivative filters of identical PID laws) are merged to the rank of
    their residue matrix: otherwise the non-minimal parallel realisation would keep
    hidden modes, e.g. poles at exactly z = 1, in the closed loop.
    """
    import scipy.linalg

    nb = np.linalg.svd(tangent.reshape(1, 3))[2][1:].T  # (3, 2), nb nb^T = I - t t^T
    eye = np.eye(3)
    firsts: list[tuple[float, np.ndarray]] = []  # (pole, residue matrix 3x3)
    others: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (a, b m x 3, c 3 x m)
    d = np.zeros((3, 3))
    laws = [(axis_controllers[ax], eye[:, i]) for i, ax in enumerate(("x", "y", "z"))]
    laws += [(cc, nb[:, j]) for j in range(2)]
    for law, vec in laws:
        d += law.d * np.outer(vec, vec)
        for blk in law.blocks:
            if blk.order == 1:
                firsts.append((float(blk.a[0, 0]), blk.c[0] * blk.b[0] * np.outer(vec, vec)))
            else:
                others.append((blk.a, blk.b[:, None] * vec[None, :], vec[:, None] * blk.c[None]))
    blocks_a, blocks_b, blocks_c = [], [], []
    used = [False] * len(firsts)
    for i, (p, _) in enumerate(firsts):
        if used[i]:
            continue
        group = [j for j in range(i, len(firsts))
                 if not used[j] and abs(firsts[j][0] - p) <= _SAME_POLE_RTOL * max(abs(p), 1e-300)]
        for j in group:
            used[j] = True
        res = sum(firsts[j][1] for j in group)
        u, sv, vt = np.linalg.svd(res)
        r = int(np.sum(sv > _RANK_RTOL * sv[0])) if sv[0] > 0 else 0
        for k in range(r):
            g = math.sqrt(sv[k])
            blocks_a.append(np.array([[p]]))
            blocks_b.append(g * vt[k][None, :])
            blocks_c.append(g * u[:, k][:, None])
    for a, b, c in others:
        blocks_a.append(a)
        blocks_b.append(b)
        blocks_c.append(c)
    if not blocks_a:
        return np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((3, 0)), d
    return (scipy.linalg.block_diag(*blocks_a), np.vstack(blocks_b), np.hstack(blocks_c), d)
