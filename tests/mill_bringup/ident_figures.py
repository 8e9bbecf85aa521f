"""One variant of examples/ident_effects.py in a process of its own, so that it runs the BLAS
threads its environment gives (test_ident_effects.py starts it with the thread count set each
way): `python ident_figures.py VARIANT` prints the variant's figures and the thread count of
each OpenBLAS loaded as JSON; `python ident_figures.py` only the thread counts (numpy's and
scipy's OpenBLAS loaded). Nothing here imports numpy before the example: its top sets the
threads first.
"""

from __future__ import annotations

import ctypes
import importlib.util
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "ident_effects.py"
# get_num_threads of OpenBLAS as numpy's and scipy's wheels build it, and as a distribution's
_GET_THREADS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
                "openblas_get_num_threads64_", "openblas_get_num_threads")


def loaded_openblas_threads() -> dict[str, int]:
    """File name -> thread count of each OpenBLAS mapped into this process (Linux: read from
    /proc/self/maps; empty where there is none, or no OpenBLAS)."""
    maps = Path("/proc/self/maps")
    if not maps.exists():
        return {}
    paths = sorted({line.split()[-1] for line in maps.read_text().splitlines()
                    if "openblas" in line.rsplit("/", 1)[-1] and ".so" in line})
    out = {}
    for path in paths:
        lib = ctypes.CDLL(path)
        name = next((n for n in _GET_THREADS if hasattr(lib, n)), None)
        if name is not None:
            out[Path(path).name] = int(getattr(lib, name)())
    return out


def figures(est: dict[str, float], r: Any) -> dict[str, Any]:
    """What the docs' row holds, as plain numbers: the roots (rad/s) with their 1-sigma
    (from the fit's Jacobian, rad/s) and the four fits (%)."""
    order = sorted(range(len(r.poles)), key=lambda i: float(r.poles[i].real))
    return {"roots": {k: float(v) for k, v in est.items()},
            "sigma": {"fast pole": float(r.pole_uncertainty[order[0]].real),
                      "slow pole": float(r.pole_uncertainty[order[1]].real),
                      "zero": float(r.zero_uncertainty[0].real)},
            "fits": [float(r.fit_id_percent), float(r.fit_val_percent),
                     float(r.fit_id_freq_percent), float(r.fit_val_freq_percent)]}


def example():
    """examples/ident_effects.py as a module."""
    spec = importlib.util.spec_from_file_location("ident_effects", EXAMPLE)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str]) -> int:
    doc: dict[str, Any] = {}
    if argv:
        ex = example()  # first: its top sets the BLAS threads before numpy loads OpenBLAS
        from mill_common.machine import load_machine_model

        with tempfile.TemporaryDirectory() as tmp:
            doc = figures(*ex.identify_variant(argv[0], load_machine_model(), Path(tmp)))
    else:
        import numpy  # noqa: F401  (loads numpy's OpenBLAS)
        import scipy.linalg  # noqa: F401  (and scipy's)
    doc["blas_threads"] = loaded_openblas_threads()
    print(json.dumps(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
