"""Commissioning on every machine of `mill_sim.machine_cases`, beside the published
controllers on the same machine: the table of the README.

For each case, `benchmarks/commission.py --case NAME --json` (the full default plan; the
simulated machine, or with `--udp` the DAQ emulator) gives the commissioned Ec, the true
machine's floor, the case's goal, the poles' errors and the margins; then the published
H-infinity controllers (`thesis_hinf`) run the same inclined circle on the true machine
under the case's disturbance, when the stability gate admits them there, and so do
controllers synthesised with the source's weights on the identified model (the design step
of a commissioning with the source's weights). Prints a Markdown
table (and `--json` the rows); exit status 1 when a case misses its goal.

    .venv/bin/python benchmarks/commission_machines.py [--cases a,b] [--udp] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import yaml

from mill_sim.machine_cases import case_names, get_case, write_case

HERE = Path(__file__).resolve().parent
PUBLISHED = HERE.parent / "src" / "mill_bringup" / "scenarios" / "thesis_hinf.yaml"


def published_ec(case_name: str, tmp: Path, controller_file: str | None = None
                 ) -> tuple[float | None, str]:
    """Ec (um) of the published H-infinity controllers (or those of `controller_file`) on
    the case's true machine under its disturbance, or None and why (the gate's refusal, or
    a fault)."""
    from mill_common.config import ConfigError
    from mill_sim.metrics import run_metrics
    from mill_sim.offline import simulate
    from mill_sim.scenario import parse_scenario
    from mill_sim.scenario_gate import gate_scenario

    case = get_case(case_name)
    model, _ = write_case(case, tmp)
    doc = yaml.safe_load(PUBLISHED.read_text())
    doc["machine"] = str(model)
    doc["disturbance"] = yaml.safe_load(case.disturbance)
    if controller_file is not None:
        doc["controller"]["file"] = controller_file
    try:
        scn = parse_scenario(yaml.safe_dump(doc), f"published on {case_name}")
        gate_scenario(scn)
    except (ConfigError, ValueError) as exc:
        text = str(exc).splitlines()[0]
        radius = text.split("pole radius ")[-1].split()[0] if "pole radius" in text else ""
        return None, "refused by the gate" + (f" (pole radius {radius})" if radius else "")
    run = simulate(scn).to_run_data()
    m = run_metrics(run, scn.path)
    if m["faults"]:
        return None, "fault: " + ", ".join(f["code"] for f in m["faults"])
    return float(m["rms_um"]["contour"]), ""


def source_weights_ec(case_name: str, identified: Path, tmp: Path) -> tuple[float | None, str]:
    """Ec (um) of H-infinity controllers synthesised with the source's weights
    (`thesis_weights`) on the commissioned identified model, on the true machine: the design
    step the commissioning had before it derived its weights from the data."""
    from mill_cli.synth import synthesize_axes
    from mill_common.machine import load_machine_model

    out = tmp / f"{case_name}_source_weights.yaml"
    try:
        synthesize_axes(load_machine_model(identified), "thesis_weights", list("xyz"), out)
    except (ValueError, TimeoutError) as exc:
        return None, f"synthesis: {str(exc).splitlines()[0][:60]}"
    return published_ec(case_name, tmp, str(out))


def commissioned(case_name: str, udp: bool) -> dict[str, Any]:
    cmd = [sys.executable, str(HERE / "commission.py"), "--case", case_name, "--json"]
    if udp:
        cmd.append("--udp")
    r = subprocess.run(cmd, capture_output=True, text=True)
    if not r.stdout.strip():
        last = (r.stderr.strip().splitlines() or ["no output"])[-1]
        return {"error": last}
    doc = json.loads(r.stdout)
    doc["met"] = r.returncode == 0
    return doc


def _f(v: float | None, digits: int = 2) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def _note(v: float | None, why: str) -> str:
    return _f(v) if v is not None else (why or "-")


def _print_table(rows: list[dict[str, Any]]) -> None:
    print("| machine | Ec commissioned (um) | floor from rest / steady (um) | goal (um) | met "
          "| worst PM (deg) "
          "/ modulus margin on the true plant | machine time (s) | published H-inf Ec "
          "(um) | source weights Ec (um) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        c = row["commissioned"]
        pub_text = _note(row["published_ec_um"], row["published_note"])
        old_text = _note(row["source_weights_ec_um"], row["source_weights_note"])
        if "error" in c:
            print(f"| {row['case']} | {c['error']} | | | no | | | {pub_text} | {old_text} |")
            continue
        tm = c.get("true_margins", {}).values()
        margins = (f"{min(m['phase_margin_deg'] for m in tm):.1f} / "
                   f"{min(m['modulus_margin'] for m in tm):.2f}") if tm else "-"
        met = "yes" if c["met"] else ("no: poles" if c.get("poles_met") is False
                                      and c["rms_um"]["contour"] <= c["goal_um"] else "no")
        if c.get("below_floor"):
            met += " (below the floor)"
        print(f"| {row['case']} | {_f(c['rms_um']['contour'])} | {_f(c['floor_true_um'])} / "
              f"{_f(c.get('floor_true_steady_um'))} "
              f"| {_f(c.get('goal_um'))} | {met} | {margins} | "
              f"{c['machine_time_s']:.1f} | {pub_text} | {old_text} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(case_names()))
    ap.add_argument("--udp", action="store_true", help="through the DAQ emulator")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--from-json", default=None, metavar="FILE",
                    help="print the table of an earlier --json run instead of running")
    args = ap.parse_args(argv)
    if args.from_json:
        rows = json.loads(Path(args.from_json).read_text())
        _print_table(rows)
        return 0 if all(r["commissioned"].get("met") for r in rows) else 1
    rows = []
    with tempfile.TemporaryDirectory(prefix="cases-") as tmp:
        for name in args.cases.split(","):
            got = commissioned(name, args.udp)
            pub, why = published_ec(name, Path(tmp))
            old, old_why = (None, "not commissioned") if "out" not in got else \
                source_weights_ec(name, Path(got["out"]) / "identified_model.yaml", Path(tmp))
            rows.append({"case": name, "description": get_case(name).description,
                         "commissioned": got, "published_ec_um": pub, "published_note": why,
                         "source_weights_ec_um": old, "source_weights_note": old_why})
            print(f"{name}: done", file=sys.stderr)
    if args.json:
        print(json.dumps(rows, indent=2, default=str))
    else:
        _print_table(rows)
    return 0 if all(r["commissioned"].get("met") for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
