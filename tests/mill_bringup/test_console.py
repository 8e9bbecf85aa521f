"""The console module (progress lines, JSON output) and the one-file-per-verb CLI layout."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np

from mill_cli import cli
from mill_cli.verbs import verb_modules
from mill_common import console

SRC = Path(__file__).resolve().parents[2] / "src"


class _Clock:
    """A clock the test advances by hand (s)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _progress_lines(capsys, tty: bool, n: int = 1000, dt: float = 0.01) -> list[str]:
    """The percentages printed for the offline loop's calls, `dt` seconds apart."""
    clock = _Clock()
    p = console.Progress("run", tty=tty, clock=clock)
    step = max(1, n // 20)  # what the offline loop does
    for k in range(0, n, step):
        p(k, n)
        clock.t += dt
    p(n, n)
    err = capsys.readouterr().err
    return [s.split(":")[1].split("%")[0].strip() for s in err.replace("\r", "\n").split("\n")
            if s]


def test_progress_off_a_terminal_prints_each_tenth(capsys):
    assert _progress_lines(capsys, tty=False) == [str(p) for p in range(0, 101, 10)]


def test_progress_on_a_terminal_redraws_at_most_ten_times_a_second(capsys):
    # 21 calls 0.06 s apart: drawn at 0, 0.12, 0.24, ... s and at the end
    assert _progress_lines(capsys, tty=True, dt=0.06) == [
        str(p) for p in (0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100)]
    assert _progress_lines(capsys, tty=True, dt=0.2) == [str(p) for p in range(0, 101, 5)]


def test_progress_with_uneven_steps_prints_the_first_call_past_each_tenth(capsys):
    # 1003 ticks: the loop reports k = 0, 50, 100, ... (4.99 % apart)
    assert _progress_lines(capsys, tty=False, n=1003) == [
        "0", "14", "24", "34", "44", "54", "64", "74", "84", "94", "100"]


def test_a_progress_line_gives_the_count_rate_and_time_left(capsys):
    clock = _Clock()
    p = console.Progress("thesis_hinf", tty=False, clock=clock)
    p(0, 10239)
    clock.t = 1.0
    p(2048, 10239)
    clock.t = 1.5
    p(10239, 10239)
    lines = capsys.readouterr().err.splitlines()
    assert lines == ["thesis_hinf:   0% (0/10239 ticks)",
                     "thesis_hinf:  20% (2048/10239 ticks, 2.05k ticks/s, 0:04 left)",
                     "thesis_hinf: 100% (10239/10239 ticks, 6.83k ticks/s)"]


def test_json_output_has_no_nan_and_plain_numbers(capsys):
    console.emit_json({"a": [float("nan"), np.float64(2.5), np.int64(3), np.bool_(True)],
                       "b": float("inf")})
    assert json.loads(capsys.readouterr().out) == {"a": [None, 2.5, 3, True], "b": None}
    assert console.root_pairs([1 + 2j, -3.0]) == [[1.0, 2.0], [-3.0, 0.0]]


def test_verbs_register_in_help_order():
    names = [m.__name__.rsplit(".", 1)[1] for m in verb_modules()]
    first = ["run", "thesis", "report", "node", "recover", "synth", "ident", "commission"]
    assert [n for n in names if n in first] == first  # later verbs may come between
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    assert list(sub.choices) == names


def _imports(path: Path, modules: set[str]) -> set[str]:
    """The project's modules imported anywhere in `path` (module level or in functions)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mill_"):
            subs = {f"{node.module}.{a.name}" for a in node.names}
            out |= (subs & modules) or {node.module}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("mill_")}
    return out


# The packages above the ROS layer: no cycle even through imports inside functions.
UPPER = ("mill_bag", "mill_sim", "mill_graph", "mill_cli", "mill_bringup")


def test_console_is_a_leaf_and_the_upper_packages_have_no_import_cycle():
    files = {}
    for f in [*SRC.glob("mill_common/mill_common/console.py"),
              *(g for pkg in UPPER for g in SRC.glob(f"{pkg}/{pkg}/**/*.py"))]:
        rel = f.relative_to(f.parents[len(f.relative_to(SRC).parts) - 2]).with_suffix("")
        files[".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)] = f
    graph = {name: _imports(f, set(files)) - {name} for name, f in files.items()}
    assert graph["mill_common.console"] == set()
    state: dict[str, int] = {}

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            assert state.get(d) != 1, f"import cycle: {' -> '.join([*stack, m, d])}"
            if d not in state:
                visit(d, [*stack, m])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])
