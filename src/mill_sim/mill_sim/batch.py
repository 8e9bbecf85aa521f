"""Batch simulation: N independent 3-axis closed loops stepped together (pure numpy).

For Monte Carlo and parameter sweeps. Every sample runs the offline loop of one scenario
(`mill_sim.offline.simulate`: measurement with disturbance and encoder quantisation ->
setpoint -> contour error and, cross-coupled, the CC correction -> axis commands, clamped
-> plant, with the scenario's one tick of delay and friction if the model has them), but
its own plant (machine model) and, optionally, its own controller spec. The laws: PID and
LTI (H-infinity) axis laws, the plug-in internal models (resonators, integral action, their
anti-windup; the adaptive variant's frequency trackers), the model-inverse feedforward, the
CC-PID and the internal-model (reference shift) cross-coupling, excitation. The arithmetic
is the cores' own, in the same order (modal state-space steps term by term as
`mill_common.lti.Stepper` generates them, the laws of `mill_control`; `batch_banks`,
`batch_models`), so a batch of varied plants gives the offline loop's numbers for each
(tested: equal to 1e-12 relative, in practice bit for bit).

Entry point::

    from mill_sim.batch import BatchLoop, perturbed_machine
    from mill_sim.scenario import load_scenario

    scn = load_scenario("thesis_hinf")
    machines = [perturbed_machine(scn.machine, gain={"x": g}) for g in (0.9, 1.0, 1.1)]
    loop = BatchLoop.from_scenario(scn, machines)     # or BatchLoop.from_scenario(scn, n=100)
    run = loop.run(keep=("measured", "effort"))      # ticks 0..n_ticks-1
    run.metrics["rms_um"]["x"]                       # (N,) per sample, as `millctl report`
    run.signals["effort"]                            # (N, n_ticks, 3) V

Each sample's laws are designed on its own machine (as `simulate(replace(scn, machine=m))`)
or, with `design=model`, all on that model (as `simulate(scn, plant=m)` with
scn.machine = model: what `millctl robust` runs). A loop is run once.

`run.metrics` holds, per sample, what `mill_sim.metrics.run_metrics` gives for a bag:
`rms_um` and `max_um` (keys x, y, z, contour, true_contour, measured_contour) and
`saturation_percent` (x, y, z), each an array of shape (N,), summed tick by tick (the
report's np.sum of a run can differ in the last bits); `run.diverged` (N,) flags samples
whose command became NaN (an unstable plant variation: the offline loop would stop with an
error). Kept signals (`keep=`, any of SIGNALS) are arrays (N, n_ticks, 3)
(`contour_magnitude`: (N, n_ticks)); the setpoint and the disturbance are the same for
every sample (`run.setpoint`, `run.disturbance`: (n_ticks, 3)).

Not modelled here: the safety supervisor of the machine side. `run.tripped` (N,) flags the
samples it would trip (a measurement beyond the travel, a following error beyond the
scenario's limit, a NaN command): the offline loop holds them from that tick on, the batch
keeps running them (rerun those offline for their numbers).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from mill_common.contract import AXES
from mill_common.lti import ModalSystem
from mill_common.machine import AxisModel, MachineModel
from mill_control.axis_law import AxisLaw
from mill_control.contour import CrossCoupling
from mill_control.internal_model import ReferenceCrossCoupling
from mill_control.specs import ControllerSpec, build_axis_law, build_cross_coupling
from mill_plant.cutting import Cutting
from mill_sim.batch_banks import LtiBank, LtiLawBank, PidBank, clip, law_bank, pow_half
from mill_sim.batch_models import FeedforwardBank, ReferenceCcBank
from mill_sim.scenario import Scenario
from mill_trajectory.planning import Trajectory
from mill_trajectory.streaming import ProgramTrajectory

__all__ = ["BatchLoop", "BatchRun", "SIGNALS", "perturbed_machine"]

SIGNALS = ("true_position", "measured", "tracking", "contour", "contour_magnitude",
           "cc_correction", "effort", "saturated")
UM = 1e6
_METRIC_KEYS = ("x", "y", "z", "contour", "true_contour")


# --------------------------------------------------------------------------------------
# plant variations
# --------------------------------------------------------------------------------------
def _per_axis(value: float | dict[str, float] | None) -> dict[str, float]:
    if value is None:
        return {a: 1.0 for a in AXES}
    if isinstance(value, dict):
        unknown = set(value) - set(AXES)
        if unknown:
            raise ValueError(f"unknown axis {sorted(unknown)} (x, y, z)")
        return {a: float(value.get(a, 1.0)) for a in AXES}
    return {a: float(value) for a in AXES}


def perturbed_machine(machine: MachineModel, gain: float | dict[str, float] | None = None,
                      speed: float | dict[str, float] | None = None) -> MachineModel:
    """A variation of `machine`: per axis G'(s) = gain * G(s / speed).

    `gain` scales the static gain (m/V), `speed` every pole and zero (a speed of 1.1 makes
    the axis 10 % faster: each root times 1.1, the DC gain unchanged). Each is one factor for
    all axes or a dict by axis; limits, encoders and friction stay the machine's.
    """
    g, s = _per_axis(gain), _per_axis(speed)
    axes: dict[str, AxisModel] = {}
    for a, ax in machine.axes.items():
        if not (g[a] > 0 and s[a] > 0):
            raise ValueError(f"axis {a}: gain and speed factors must be > 0")
        n, d = len(ax.num) - 1, len(ax.den) - 1
        # G(s/v): multiply num and den by v^deg(den) -> coefficient of s^i times v^(deg-i)
        num = tuple(g[a] * c * s[a] ** (d - (n - i)) for i, c in enumerate(ax.num))
        den = tuple(c * s[a] ** i for i, c in enumerate(ax.den))
        axes[a] = replace(ax, num=num, den=den)
    return replace(machine, axes=axes, source=f"{machine.source} (perturbed)")


def _needs_model(spec: ControllerSpec) -> bool:
    """True when a spec's laws are designed on the axis models (not only their limits)."""
    return (getattr(spec, "feedforward", None) is not None
            or getattr(spec, "internal_model", None) is not None)


def _build_laws(specs: Sequence[ControllerSpec], designs: Sequence[MachineModel], rate: float
                ) -> tuple[list[list[AxisLaw]], list[object]]:
    """Per sample the three `AxisLaw`s and the cross-coupling (or None) the offline loop
    builds for `spec` on the design model; built once for samples that share them."""
    axis_built: dict[tuple, AxisLaw] = {}
    cc_built: dict[tuple, object] = {}
    laws, ccs = [], []
    for spec, d in zip(specs, designs):
        model = _needs_model(spec)
        limits = [d.axes[a].command_limit_v for a in AXES]
        row = []
        for a, lim in zip(AXES, limits):
            key = (id(spec), a, lim, id(d.axes[a]) if model else None)
            if key not in axis_built:
                axis_built[key] = build_axis_law(spec, a, rate, d)
            row.append(axis_built[key])
        laws.append(row)
        cc_key = (id(spec), min(limits), tuple(id(d.axes[a]) for a in AXES) if model else None)
        if cc_key not in cc_built:
            cc_built[cc_key] = build_cross_coupling(spec, rate, min(limits), d)
        ccs.append(cc_built[cc_key])
    return laws, ccs


def _setpoint_table(traj: Trajectory, n_ticks: int) -> tuple[np.ndarray, ...]:
    """Setpoint position [m], velocity [m/s], acceleration [m/s^2] and path tangent of ticks
    0..n_ticks-1, (n, 3) each, held at the last sample beyond the trajectory (as its
    `setpoint(k)`)."""
    rows = np.minimum(np.arange(n_ticks), traj.n_ticks - 1)
    if isinstance(traj, ProgramTrajectory):
        pos, vel, acc, tangent, _ = traj.sample(rows)
        return pos, vel, acc, tangent
    return traj.position[rows], traj.velocity[rows], traj.acceleration[rows], traj.tangent[rows]


# --------------------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------------------
@dataclass
class BatchRun:
    """What a batch run gives (see the module docstring); N samples, T ticks."""

    n_ticks: int
    setpoint: np.ndarray  # (T, 3) m
    disturbance: np.ndarray  # (T, 3) m
    signals: dict[str, np.ndarray]  # name -> (N, T, 3) (contour_magnitude: (N, T))
    metrics: dict[str, dict[str, np.ndarray]]  # rms_um / max_um / saturation_percent
    diverged: np.ndarray  # (N,) bool
    tripped: np.ndarray  # (N,) bool: the offline loop's safety supervisor would trip
    elapsed_s: float  # stepping time (s)


class BatchLoop:
    """N closed loops of one scenario (own machines and controller specs per sample).

    `design`: the model every sample's laws are designed on (feedforward, internal models;
    the safety supervisor's travel), as `offline.simulate(scn, plant=m)` designs them on
    `scn.machine`; None: each sample's own machine, as `simulate(replace(scn, machine=m))`.
    """

    def __init__(self, scn: Scenario, machines: Sequence[MachineModel],
                 controllers: Sequence[ControllerSpec] | None = None,
                 design: MachineModel | None = None) -> None:
        if not machines:
            raise ValueError("batch: need at least one sample")
        specs = list(controllers) if controllers is not None else [scn.controller] * len(
            machines)
        if len(specs) != len(machines):
            raise ValueError(f"batch: {len(machines)} machines but {len(specs)} controllers")
        if len({s.cross_coupled for s in specs}) != 1:
            raise ValueError("batch: mixes cross-coupled and plain controllers")
        if any(isinstance(t, Cutting) for t in scn.disturbances):
            raise ValueError("batch: the cutting load is not modelled (run a cut offline)")
        self.scenario = scn
        self.size = len(machines)
        rate = scn.rate_hz
        discrete: dict[int, ModalSystem] = {}  # one discretisation per distinct axis model
        for m in machines:
            for ax in m.axes.values():
                if id(ax) not in discrete:
                    discrete[id(ax)] = ax.discrete(rate)
        # per sample the ZOH plant of each axis (m/V), as the simulator steps it
        self.plant_systems = [{a: discrete[id(m.axes[a])] for a in AXES} for m in machines]
        self.plant = LtiBank([[p[a] for a in AXES] for p in self.plant_systems])
        col = np.array  # (3, S) tables from per-sample rows
        self.plant_limit = col([[m.axes[a].command_limit_v for a in AXES] for m in machines]).T
        self.resolution = col([[m.axes[a].encoder_resolution_m for a in AXES]
                               for m in machines]).T
        fr = [[m.axes[a].friction for a in AXES] for m in machines]
        self.friction = col([[f is not None for f in r] for r in fr]).T
        self.f_static, self.f_coulomb, self.f_stuck = (
            col([[getattr(f, k) if f is not None else 0.0 for f in r] for r in fr]).T
            for k in ("static_v", "coulomb_v", "stuck_velocity_m_s"))
        # the laws: what the offline loop builds (`build_axis_law`, `build_cross_coupling`)
        # on each sample's design model, read into arrays
        designs = [design or m for m in machines]
        self.travel = tuple(col([[getattr(d.axes[a], k) for a in AXES] for d in designs]).T
                            for k in ("travel_min_m", "travel_max_m"))
        axis_laws, ccs = _build_laws(specs, designs, rate)
        self.laws, self.excitation = law_bank([[law.feedback for law in row]
                                               for row in axis_laws])
        ffs = [[law.feedforward for law in row] for row in axis_laws]
        self.feedforward = (FeedforwardBank(ffs) if any(f is not None for r in ffs for f in r)
                            else None)
        self.cc: PidBank | None = None
        self.reference_cc: ReferenceCcBank | None = None
        kinds = {type(cc) for cc in ccs}
        if len(kinds) != 1:
            raise ValueError("batch: mixes kinds of cross-coupling")
        if kinds == {CrossCoupling}:
            self.cc = PidBank([cc._pids for cc in ccs])  # type: ignore[attr-defined]
        elif kinds == {ReferenceCrossCoupling}:
            self.reference_cc = ReferenceCcBank(ccs)  # type: ignore[arg-type]

    @classmethod
    def from_scenario(cls, scn: Scenario, machines: Sequence[MachineModel] | None = None,
                      n: int | None = None,
                      controllers: Sequence[ControllerSpec] | None = None,
                      design: MachineModel | None = None) -> BatchLoop:
        """`machines` (one per sample), or `n` copies of the scenario's machine; `design`:
        see the class."""
        if machines is None:
            if n is None or n < 1:
                raise ValueError("batch: give machines or n >= 1")
            machines = [scn.machine] * n
        elif n is not None and n != len(machines):
            raise ValueError(f"batch: n={n} but {len(machines)} machines")
        return cls(scn, machines, controllers, design)

    def run(self, n_ticks: int | None = None, keep: Sequence[str] = (),
            progress: Callable[[int, int], None] | None = None,
            true_contour: bool = True, chunk_ticks: int = 256) -> BatchRun:
        """Step every sample for `n_ticks` (default: the scenario's) from rest.

        `true_contour=False` skips the distance of the true position to the path (NaN in
        the metrics), which costs about as much as the stepping itself.
        """
        scn = self.scenario
        t_count = scn.n_ticks if n_ticks is None else int(n_ticks)
        s_count = self.size
        pos_t, vel_t, acc_t, tan_t = _setpoint_table(scn.trajectory, t_count)
        dist = _rows(scn.disturbance_table().array, t_count)
        exc = self.excitation
        if exc is not None:
            exc_t = _rows(exc.T, t_count)
        stores = _stores(keep, t_count, s_count)
        acc = _Metrics(scn, s_count, chunk_ticks if true_contour else 0)
        zero3 = np.zeros((3, s_count))
        res = self.resolution
        quantised = res > 0
        res_div = np.where(quantised, res, 1.0)
        held = zero3
        y_prev = zero3
        ext = _Extremes(s_count, bool(scn.safety.following_error_m))
        cc, ref_cc = self.cc, self.reference_cc
        observe = (self.laws.observe if isinstance(self.laws, LtiLawBank)
                   and self.laws.adaptive is not None else None)
        ffb = self.feedforward
        ff_t = ffb.table(pos_t, vel_t, acc_t) if ffb is not None else None
        step_every = max(1, t_count // 20)
        t_start = time.perf_counter()
        for k in range(t_count):
            true = self.plant.output(zero3)
            yd = true + dist[k][:, None]
            y = np.where(quantised, np.floor(yd / res_div + 0.5) * res, yd)
            pos = pos_t[k][:, None]
            tan = tan_t[k]
            e = pos - y
            ext.measured(y, e)
            along = e[0] * tan[0] + e[1] * tan[1] + e[2] * tan[2]
            ce = e - along * tan[:, None]
            mag2 = ce[0] * ce[0] + ce[1] * ce[1] + ce[2] * ce[2]
            mag = np.sqrt(mag2)  # the kept signal: mag2 ** 0.5 as the cores, after the loop
            # the cross-coupling (volts to the command, or metres to the error) and the
            # feedforward, in `AxisLaw.step`'s order
            corr = zero3
            ff = zero3
            e_law = e
            if cc is not None:
                corr = ff = cc.step(ce, zero3)[0]
            elif ref_cc is not None:
                corr = ref_cc.step(ce)
                e_law = e + corr
            if ff_t is not None:
                ff = ff + ff_t[k]
            elif ffb is not None:
                ff = ff + ffb.step(pos_t[k], vel_t[k], acc_t[k])
            if exc is not None:
                ff = ff + exc_t[k][:, None]
            if observe is not None:
                observe(y)
            u, sat = self.laws.step(e_law, ff)
            np.maximum(ext.u_nan, u, out=ext.u_nan)
            applied = u
            if scn.delay_ticks:
                applied, held = held, u
            ua = clip(applied, self.plant_limit)
            if self.friction.any():
                ua, y_prev = self._friction(ua, true, y_prev)
            self.plant.update(ua)
            acc.add(k, e, mag, sat, true, y)
            if stores:
                now = {"true_position": true, "measured": y, "tracking": e, "contour": ce,
                       "contour_magnitude": mag2, "cc_correction": corr, "effort": u,
                       "saturated": sat}
                for name, arr in stores.items():
                    arr[k] = now[name]
            if progress is not None and k % step_every == 0:
                progress(k, t_count)
        elapsed = time.perf_counter() - t_start
        if progress is not None:
            progress(t_count, t_count)
        if "contour_magnitude" in stores:
            stores["contour_magnitude"] = pow_half(stores["contour_magnitude"])
        signals = {name: (arr.transpose(1, 0) if arr.ndim == 2 else arr.transpose(2, 0, 1))
                   for name, arr in stores.items()}
        diverged = np.asarray(np.isnan(ext.u_nan).any(axis=0))
        inside = self._inside(ext.y_min, ext.y_max, ext.e_max)
        return BatchRun(t_count, pos_t, dist, signals, acc.result(t_count), diverged,
                        diverged | ~inside, elapsed)

    def _inside(self, y_min: np.ndarray, y_max: np.ndarray, e_max: np.ndarray) -> np.ndarray:
        """(S,) bool: each sample's measurement stayed within the travel and its tracking
        error within the following-error limit (when set) over the whole run."""
        lo, hi = self.travel
        inside = np.asarray(((lo <= y_min) & (y_max <= hi)).all(axis=0))
        fe = self.scenario.safety.following_error_m
        if fe:
            inside &= (e_max <= fe).all(axis=0)
        return inside

    def _friction(self, u: np.ndarray, y: np.ndarray, y_prev: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """`mill_plant.sim.AxisPlant._with_friction` on the axes that have friction."""
        v = (y - y_prev) * self.scenario.rate_hz
        stuck = np.abs(v) < self.f_stuck
        moving = u - np.copysign(self.f_coulomb, v)
        breaking = np.where(np.abs(u) <= self.f_static, 0.0, u - np.copysign(self.f_coulomb, u))
        out = np.where(stuck, breaking, moving)
        on = self.friction
        return np.where(on, out, u), np.where(on, y, y_prev)


class _Metrics:
    """Running RMS / max / saturation per sample; the true contour error in chunks."""

    def __init__(self, scn: Scenario, s_count: int, chunk: int) -> None:
        self.sumsq = np.zeros((4, s_count))
        self.peak = np.zeros((4, s_count))
        self.sat = np.zeros((3, s_count))
        self.true_sumsq = np.zeros(s_count)
        self.true_peak = np.zeros(s_count)
        self.meas_sumsq = np.zeros(s_count)
        self.meas_peak = np.zeros(s_count)
        self.path = scn.path
        self.chunk = np.zeros((chunk, 3, s_count))
        self.meas_chunk = np.zeros((chunk, 3, s_count))
        self.filled = 0

    def add(self, k: int, e: np.ndarray, mag: np.ndarray, sat: np.ndarray,
            true: np.ndarray, measured: np.ndarray) -> None:
        v = np.concatenate([e, mag[None]])
        self.sumsq += v * v
        np.maximum(self.peak, np.abs(v), out=self.peak)
        self.sat += sat
        if len(self.chunk):
            self.chunk[self.filled] = true
            self.meas_chunk[self.filled] = measured
            self.filled += 1
            if self.filled == len(self.chunk):
                self._flush()

    def _flush(self) -> None:
        f = self.filled
        if not f:
            return
        s_count = self.chunk.shape[2]
        for chunk, sumsq, peak in ((self.chunk, self.true_sumsq, self.true_peak),
                                   (self.meas_chunk, self.meas_sumsq, self.meas_peak)):
            pts = chunk[:f].transpose(0, 2, 1).reshape(-1, 3)
            d = self.path.distance(pts).reshape(f, s_count)
            sumsq += np.sum(d * d, axis=0)
            np.maximum(peak, np.max(d, axis=0), out=peak)
        self.filled = 0

    def result(self, t_count: int) -> dict[str, dict[str, np.ndarray]]:
        self._flush()
        n = max(t_count, 1)
        if not len(self.chunk):
            for a in (self.true_sumsq, self.true_peak, self.meas_sumsq, self.meas_peak):
                a[:] = np.nan
        rms = np.sqrt(self.sumsq / n) * UM
        peak = self.peak * UM
        return {
            "rms_um": {**dict(zip(_METRIC_KEYS[:4], rms)),
                       "true_contour": np.sqrt(self.true_sumsq / n) * UM,
                       "measured_contour": np.sqrt(self.meas_sumsq / n) * UM},
            "max_um": {**dict(zip(_METRIC_KEYS[:4], peak)), "true_contour": self.true_peak * UM,
                       "measured_contour": self.meas_peak * UM},
            "saturation_percent": dict(zip(AXES, 100.0 * self.sat / n)),
        }


def _rows(table: np.ndarray, t_count: int) -> np.ndarray:
    """(t_count, 3): the table's first rows, zeros past its end (a disturbance or excitation
    table shorter than the run)."""
    out = np.zeros((t_count, 3))
    m = min(t_count, len(table))
    out[:m] = table[:m]
    return out


def _stores(keep: Sequence[str], t_count: int, s_count: int) -> dict[str, np.ndarray]:
    """Arrays for the kept signals, tick-major: (T, 3, S), `contour_magnitude` (T, S);
    ValueError for a name not in SIGNALS."""
    unknown = set(keep) - set(SIGNALS)
    if unknown:
        raise ValueError(f"batch: unknown signals {sorted(unknown)} (of {SIGNALS})")
    stores = {name: np.zeros((t_count, 3, s_count), dtype=bool if name == "saturated"
                             else float) for name in keep if name != "contour_magnitude"}
    if "contour_magnitude" in keep:
        stores["contour_magnitude"] = np.zeros((t_count, s_count))
    return stores


class _Extremes:
    """NaN-propagating extremes over a batch run, per axis and sample (3, S): the commands
    (NaN: diverged), the measurement (against the travel) and |tracking error| (against the
    following-error limit): the safety supervisor's checks of each tick, judged after."""

    def __init__(self, s_count: int, following_error: bool) -> None:
        self.u_nan = np.zeros((3, s_count))
        self.y_min, self.y_max = np.full((3, s_count), np.inf), np.full((3, s_count), -np.inf)
        self.e_max = np.zeros((3, s_count))
        self._fe = following_error

    def measured(self, y: np.ndarray, e: np.ndarray) -> None:
        """One tick's measurement y and tracking error e (m)."""
        np.minimum(self.y_min, y, out=self.y_min)
        np.maximum(self.y_max, y, out=self.y_max)
        if self._fe:
            np.maximum(self.e_max, np.abs(e), out=self.e_max)
