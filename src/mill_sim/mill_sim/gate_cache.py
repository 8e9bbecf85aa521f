"""The stability gate's verdict, cached: a loop that passed is not re-checked unchanged.

The gate (`scenario_gate.gate_scenario`) costs more than the offline run of a shipped scenario
(scipy's root finding on 3000-point margin grids). Its verdict depends only on its inputs,
so a passed gate is stored under a key that hashes all of them:

- the controller spec (for `hinf`: also the controller file's bytes) and the machine
  model's numbers (every axis' transfer function, limits, encoder, travel, friction, as
  exact reprs), the control rate and the scenario's gate thresholds;
- cross-coupled loops: the path tangents along which the 3-axis loop is checked;
- the source of the code that builds and judges the loops (gate, scenario_gate, hinf, pid, specs,
  lti, model) and the numpy and scipy versions.

Only passed gates are stored (a refused controller is re-checked and refused every time);
spec types not listed here are never cached. Location: `$MILL_CACHE_DIR`, else
`$XDG_CACHE_HOME/mill-motion`, else `~/.cache/mill-motion` (never the source tree of an
install), file `gate/<sha256>.json`, written atomically. An unwritable or unreadable cache
only means the gate is computed.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mill_common.contract import AXES
from mill_common.numcache import cache_dir
from mill_control.specs import CcPidSpec, ExcitationSpec, HinfSpec
from mill_sim.scenario import Scenario

__all__ = ["CachedGate", "cache_dir", "gate_key", "cached_gate_scenario"]

_CODE = ("mill_control.gate", "mill_control.hinf", "mill_control.pid", "mill_control.specs",
         "mill_control.internal_model", "mill_common.lti", "mill_common.machine",
         "mill_sim.scenario_gate")


@dataclass
class CachedGate:
    """A passed gate read back: what `runs` uses of a `scenario_gate.ScenarioGate`."""

    summary: dict[str, Any]
    warnings: list[str] = field(default_factory=list)
    cached: bool = True

    def summary_dict(self) -> dict[str, Any]:
        return self.summary


def _code_digest() -> bytes:
    h = hashlib.sha256()
    for name in _CODE:
        spec = importlib.util.find_spec(name)
        origin = spec.origin if spec is not None else None
        h.update(name.encode() + b"\0" + (Path(origin).read_bytes() if origin else b"?"))
    for dist in ("numpy", "scipy"):
        try:
            h.update(importlib.metadata.version(dist).encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(b"-")
    return h.digest()


def gate_key(scn: Scenario) -> str | None:
    """The cache key of the scenario's gate, None if its controller kind is not cached."""
    spec = scn.controller
    h = hashlib.sha256(_code_digest())
    if isinstance(spec, HinfSpec):
        from mill_common.userfile import MAX_YAML_BYTES, read_user_bytes
        from mill_control.hinf import shipped_controller_path

        h.update(repr(spec).encode())
        h.update(read_user_bytes(shipped_controller_path(spec.file), "controller file",
                                 MAX_YAML_BYTES))
        if spec.cross_coupled:
            h.update(np.ascontiguousarray(scn.trajectory.tangent, dtype=float).tobytes())
    elif isinstance(spec, CcPidSpec):
        h.update(repr(spec).encode())
        from mill_sim.scenario_gate import gate_tangents

        h.update(np.ascontiguousarray(gate_tangents(scn)).tobytes())  # what the gate checks
    elif isinstance(spec, ExcitationSpec):
        h.update(repr(("excitation", spec.hold)).encode())
    else:
        return None
    h.update(repr([scn.machine.axes[a] for a in AXES]).encode())
    h.update(repr((float(scn.rate_hz), scn.gate)).encode())
    return h.hexdigest()


def _read(path: Path) -> CachedGate | None:
    try:
        data = json.loads(path.read_text())
        summary, warnings = data["summary"], data["warnings"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not (isinstance(summary, dict) and summary.get("ok") is True
            and isinstance(warnings, list)):
        return None
    return CachedGate(summary, [str(w) for w in warnings])


def _write(path: Path, gate: Any, scn: Scenario) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        body = json.dumps({"scenario": scn.name, "rate_hz": scn.rate_hz,
                           "summary": gate.summary_dict(), "warnings": list(gate.warnings)})
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".gate-", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(body)
        os.replace(tmp, path)
    except OSError:
        return  # a cache that cannot be written is no cache


def cached_gate_scenario(scn: Scenario) -> Any:
    """`scenario_gate.gate_scenario(scn)`, or its stored verdict if this exact loop passed before.

    Raises GateError like the gate (refusals are never cached)."""
    key = gate_key(scn)
    path = cache_dir() / "gate" / f"{key}.json" if key else None
    if path is not None and path.is_file():
        hit = _read(path)
        if hit is not None:
            return hit
    from mill_sim.scenario_gate import gate_scenario

    gate = gate_scenario(scn)
    if path is not None:
        _write(path, gate, scn)
    return gate
