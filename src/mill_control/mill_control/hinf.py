"""LTI axis controllers (the published H-infinity ones and synthesised ones).

Controller files (YAML, read through `mill_common.config`)::

    input_unit: um          # unit of the tracking error the data applies to: m, mm or um
    output_unit: V
    description: ...        # optional
    axes:                   # any subset of x, y, z
      x: {form: zpk, zeros: [-1.6e4, [-0.8, 2.7]], poles: [...], gain: 5.2563e5}
      y: {form: tf, num: [...], den: [...]}          # descending powers of s
      z: {form: ss, a: [[...], ...], b: [...], c: [...], d: 0.0}

In `zpk` data a plain number is a real root and a pair `[re, im]` (im != 0) stands for the
conjugate pair re +- i|im|. All systems are continuous-time (s in rad/s). At load the gains
are converted to SI: volts per metre of error (x1e6 for `um`, x1e3 for `mm`).

`LtiAxisController` runs one such controller at a fixed rate with pure Python floats.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path

import numpy as np

from mill_common.config import ConfigError, Section, check_number, load_yaml
from mill_common.contract import AXES
from mill_common.lti import ModalSystem, modal_from_ss, modal_from_tf, modal_from_zpk
from mill_common.resources import shipped_file

__all__ = [
    "INPUT_UNITS",
    "LtiAxisController",
    "conditioning_is_damped",
    "load_controller_file",
    "parse_controller_section",
    "shipped_controller_path",
]

# error unit -> factor from "V per unit" to "V per metre"
INPUT_UNITS: dict[str, float] = {"m": 1.0, "mm": 1e3, "um": 1e6}
# A discrete controller's dt must equal 1/rate to this (relative): the same number twice.
_DT_RTOL = 1e-12
# A feedthrough |D| below this fraction of the controller's peak gain is negligible: the
# anti-windup then holds the state instead of dividing by D.
_NEGLIGIBLE_D = 1e-6
# Conditioning (Hanus) is used where the clamped controller's modes below half the Nyquist
# frequency have at least this damping ratio (see `conditioning_is_damped`).
CONDITIONING_MIN_DAMPING = 0.1


def conditioning_is_damped(disc: ModalSystem, min_damping: float = CONDITIONING_MIN_DAMPING
                           ) -> bool:
    """Whether Hanus conditioning keeps a discrete controller well damped while clamped.

    Fed the realisable error e + (u_clamped - u) / D, the controller's state moves with
    A - B C / D: its own zeros. A notch's lightly damped zeros (a controller that cancels
    a structural mode) then ring at the mode while the command is clamped, and a zero in
    the right half-plane runs away. True when every eigenvalue z of A - B C / D below half
    the Nyquist frequency (s = ln(z) / dt, |Im s| < pi / (2 dt)) has a damping ratio
    -Re s / |s| of at least `min_damping` (those above are not judged: the bilinear
    transform puts a strictly proper controller's zero at infinity at z = -1). False
    without a feedthrough (D = 0) or without a period.
    """
    d = float(disc.d)
    dt = disc.dt
    if d == 0.0 or dt is None or disc.order == 0:
        return d != 0.0 and dt is not None
    a, b, c, _ = disc.to_ss()
    z = np.linalg.eigvals(a - b @ c / d).astype(complex)
    with np.errstate(divide="ignore"):
        s = np.log(z) / dt
    low = np.abs(s.imag) < 0.5 * math.pi / dt
    mag = np.abs(s[low])
    zeta = np.where(mag > 0, -s[low].real / np.where(mag > 0, mag, 1.0), 1.0)
    return bool(np.all(np.isfinite(s[low])) and np.all(zeta >= min_damping))


# --------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------
def shipped_controller_path(name: str) -> Path:
    """A shipped controller file name (e.g. `published_hinf`) or a controller file path.

    Shipped files live in the source tree (`mill_control/config/controllers`) and in the
    installed share directory (`<prefix>/share/mill_control/config/controllers`).
    """
    return shipped_file("mill_control", "config/controllers", name, "controller file")


def load_controller_file(path: str | Path) -> dict[str, ModalSystem]:
    """Read a controller file; continuous ModalSystems in V/m keyed by axis name."""
    top, _ = load_yaml(path, "controller file")
    return parse_controller_section(top)


def parse_controller_section(top: Section) -> dict[str, ModalSystem]:
    """Controllers from an already-parsed top-level Section (V/m, continuous)."""
    unit = top.string("input_unit", choices=tuple(INPUT_UNITS))
    top.string("output_unit", choices=("V",))
    top.string("description", default="")
    axes = top.section("axes")
    factor = INPUT_UNITS[unit]
    out: dict[str, ModalSystem] = {}
    for ax in AXES:
        if axes.has(ax):
            out[ax] = _parse_system(axes.section(ax)).scaled(factor)
    axes.finish()
    top.finish()
    if not out:
        raise ConfigError(f"{axes.where}: no axis given (expected some of x, y, z)")
    return out


def _roots(sec: Section, key: str) -> list[complex]:
    raw = sec.raw(key)
    name = f"{sec.where}.{key}"
    if not isinstance(raw, list):
        raise ConfigError(f"{name}: expected a list of roots, got {type(raw).__name__}")
    roots: list[complex] = []
    for i, r in enumerate(raw):
        where = f"{name}[{i}]"
        if isinstance(r, list):
            if len(r) != 2:
                raise ConfigError(f"{where}: a complex root is a pair [re, im], got {r!r}")
            re, im = (_finite(v, f"{where}[{j}]") for j, v in enumerate(r))
            if im == 0.0:
                raise ConfigError(f"{where}: imaginary part is 0; write a real root as a number")
            roots += [complex(re, abs(im)), complex(re, -abs(im))]
        else:
            roots.append(complex(_finite(r, where)))
    return roots


def _finite(v: object, where: str) -> float:
    return check_number(where, v)  # the one check of numbers a file gives


def _matrix(sec: Section, key: str) -> np.ndarray:
    raw = sec.raw(key)
    name = f"{sec.where}.{key}"
    if not isinstance(raw, list) or not all(isinstance(r, list) for r in raw):
        raise ConfigError(f"{name}: expected a list of rows (list of lists of numbers)")
    n = len(raw)
    for i, row in enumerate(raw):
        if len(row) != n:
            raise ConfigError(f"{name}[{i}]: expected {n} numbers (a is square), got {len(row)}")
    return np.array([[_finite(v, f"{name}[{i}][{j}]") for j, v in enumerate(row)]
                     for i, row in enumerate(raw)], dtype=float).reshape(n, n)


_FORM_KEYS = {"zpk": ("zeros", "poles", "gain"), "tf": ("num", "den"), "ss": ("a", "b", "c", "d")}


def _parse_system(sec: Section) -> ModalSystem:
    form = sec.string("form", choices=tuple(_FORM_KEYS))
    known = ("form",) + _FORM_KEYS[form]
    for key in sec.data:
        if key not in known:  # before the required-key checks: name the misspelt key
            hint = difflib.get_close_matches(str(key), known, n=1)
            extra = f" (did you mean '{hint[0]}'?)" if hint else (
                f" (form {form} takes: {', '.join(known)})")
            raise ConfigError(f"{sec.where}.{key}: unknown key{extra}")
    try:
        if form == "zpk":
            zeros, poles = _roots(sec, "zeros"), _roots(sec, "poles")
            gain = sec.number("gain")
            if len(zeros) > len(poles):
                raise ConfigError(f"{sec.where}: improper controller: {len(zeros)} zeros > "
                                  f"{len(poles)} poles")
            sys_ = modal_from_zpk(zeros, poles, gain)
        elif form == "tf":
            num = np.trim_zeros(np.array(sec.numbers("num", min_length=1)), "f")
            den = np.trim_zeros(np.array(sec.numbers("den", min_length=1)), "f")
            if len(den) == 0:
                raise ConfigError(f"{sec.where}.den: denominator is zero")
            if len(num) > len(den):
                raise ConfigError(f"{sec.where}: improper controller: numerator degree "
                                  f"{len(num) - 1} > denominator degree {len(den) - 1}")
            sys_ = modal_from_tf(num, den)
        else:
            a = _matrix(sec, "a")
            n = a.shape[0]
            b = np.array(sec.numbers("b", length=n))
            c = np.array(sec.numbers("c", length=n))
            d = sec.number("d")
            sys_ = modal_from_ss(a, b, c, d)
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{sec.where}: {exc}") from None
    sec.finish()
    return sys_


# --------------------------------------------------------------------------------------
# the running controller
# --------------------------------------------------------------------------------------
class LtiAxisController:
    """One axis' LTI controller run at `rate_hz`: error (m) in, command (V) out.

    The continuous controller (V/m) is optionally reduced (DC-matched residualisation of
    the modes faster than `reduce_above_rad_s`, rad/s) and discretised ('tustin' or 'zoh');
    an already discrete system with dt = 1/rate_hz is used as is. The output is always
    clamped to +-limit_v.

    Anti-windup (`anti_windup=True`, off by default) is the conditioning technique of
    Hanus: when the output clamps, the state is updated with the "realisable" error
    e_r = e + (u_clamped - u)/D, the error for which the controller would have produced
    exactly the clamped command, so the state stays consistent with what the actuator
    really received. It needs a feedthrough D; if |D| is negligible (below 1e-6 of the
    controller's peak gain) the state is simply held while clamped. Where conditioning
    would leave the clamped controller lightly damped (`conditioning_is_damped`: a notch's
    zeros), the state moves with the error itself while clamped.
    """

    def __init__(self, system: ModalSystem, rate_hz: float, method: str = "tustin",
                 reduce_above_rad_s: float | None = None, limit_v: float = 10.0,
                 anti_windup: bool = False) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be positive and finite, got {rate_hz}")
        if not (math.isfinite(limit_v) and limit_v > 0):
            raise ValueError(f"limit_v must be positive and finite, got {limit_v}")
        dt = 1.0 / rate_hz
        if system.dt is not None:
            if reduce_above_rad_s is not None:
                raise ValueError("reduce the continuous controller, not a discrete one")
            if not math.isclose(system.dt, dt, rel_tol=_DT_RTOL):
                raise ValueError(f"discrete controller has dt {system.dt} s, not 1/{rate_hz}")
            disc = system
        else:
            cont = system
            if reduce_above_rad_s is not None:
                cont = cont.residualize_above(reduce_above_rad_s)
            disc = cont.discretize(dt, method)
        self.discrete: ModalSystem = disc
        self.rate_hz = float(rate_hz)
        self.limit_v = float(limit_v)
        self.anti_windup = bool(anti_windup)
        self._stepper = disc.stepper()
        self._output = self._stepper.output
        self._update = self._stepper.update
        d = float(disc.d)
        w = np.logspace(-4, math.log10(math.pi * rate_hz), 400)
        peak = float(np.max(np.abs(disc.freqresp(w)))) if disc.order else abs(d)
        self._d_inv = 1.0 / d if abs(d) > _NEGLIGIBLE_D * peak else None
        if self._d_inv is not None and not conditioning_is_damped(disc):
            self._d_inv = 0.0  # clamped, the state moves with the error itself

    @property
    def order(self) -> int:
        return self.discrete.order

    def reset(self) -> None:
        """Zero the controller state."""
        self._stepper.reset()

    def step(self, error_m: float, feedforward_v: float = 0.0) -> tuple[float, bool]:
        """One tick: u = C x + D e + ff clamped to +-limit_v, then the state update.

        Returns (command in V, saturated flag).
        """
        u = self._output(error_m) + feedforward_v
        lim = self.limit_v
        if -lim <= u <= lim:
            self._update(error_m)
            return u, False
        if u != u:
            raise ValueError(f"controller output is NaN (error {error_m!r} m)")
        uc = lim if u > lim else -lim
        if not self.anti_windup:
            self._update(error_m)
        elif self._d_inv is not None:
            self._update(error_m + (uc - u) * self._d_inv)
        # else: hold the state while clamped
        return uc, True
