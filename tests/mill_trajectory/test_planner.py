"""The program planner (pieces, speedplan, streaming): time-optimal pieces, blends within
tolerance, limits on random programs (seeded), exact stops, arcs, rapids, lazy sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
import ruckig

from mill_trajectory.gcode import Move, parse_program
from mill_trajectory.paths import Arc, Line
from mill_trajectory.pieces import MotionLimits
from mill_trajectory.scurve import ScurveLimits, change_distance, plan_scurve, reachable_speed
from mill_trajectory.speedplan import segment_phases
from mill_trajectory.streaming import CHUNK_TICKS, plan_program

LIM = MotionLimits(feed=2e-3, rapid=4e-3, acceleration=5e-3, jerk=5e-2)
SLACK = 1 + 1e-9


def _plan(text: str, lim: MotionLimits = LIM, rate: float = 1000.0, origin=(0, 0, 0)):
    return plan_program(parse_program(text, "t.ngc", origin), lim, rate)


def test_single_segments_match_ruckig_with_end_speeds() -> None:
    """Each piece's profile takes Ruckig's time-optimal duration (0.1 % here; issue: 1 %)."""
    rng = np.random.default_rng(8)
    otg = ruckig.Ruckig(1)
    worst = 0.0
    for _ in range(60):
        vmax, a, j = 10 ** rng.uniform(-3.5, -1.5), 10 ** rng.uniform(-2.5, -0.5), \
            10 ** rng.uniform(-1.5, 1)
        v0, v1 = vmax * rng.uniform(0, 1, 2) * (rng.uniform() < 0.8)
        length = change_distance(np.array(min(v0, v1)), np.array(max(v0, v1)), a, j) * \
            rng.uniform(1.0, 20.0) + 1e-7
        dur, _ = segment_phases(np.array([length]), np.array([vmax]), np.array([v0]),
                                np.array([v1]), a, j)
        inp = ruckig.InputParameter(1)
        inp.current_position, inp.current_velocity = [0.0], [v0]
        inp.target_position, inp.target_velocity = [length], [v1]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [vmax], [a], [j]
        traj = ruckig.Trajectory(1)
        assert otg.calculate(inp, traj) == ruckig.Result.Working
        worst = max(worst, abs(dur.sum() / traj.duration - 1.0))
    assert worst < 1e-3


def test_rest_to_rest_piece_is_the_seven_phase_core() -> None:
    lim = ScurveLimits(2e-3, 5e-3, 5e-2)
    for length in (1e-6, 1e-4, 3e-3):
        dur, _ = segment_phases(np.array([length]), np.array([lim.velocity]), np.zeros(1),
                                np.zeros(1), lim.acceleration, lim.jerk)
        assert dur.sum() == pytest.approx(plan_scurve(length, lim).duration, rel=1e-9)


def test_reachable_speed_inverts_change_distance() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        v0, length = 10 ** rng.uniform(-5, -2), 10 ** rng.uniform(-8, -2)
        a, j = 10 ** rng.uniform(-3, 0), 10 ** rng.uniform(-2, 1)
        v1 = reachable_speed(v0, length, a, j)
        assert float(change_distance(np.array(v0), np.array(v1), a, j)) == pytest.approx(
            length, rel=1e-9)


def _programmed(moves: list[Move]):
    """The programmed path, move by move, with the independent path primitives."""
    out = []
    for m in moves:
        if m.kind in ("rapid", "line"):
            out.append(Line(m.start, m.end))
        elif m.kind == "arc":
            out.append(Arc(m.center, m.start, m.normal, math.degrees(m.sweep_rad)))
    return out


def _random_program(rng: np.random.Generator) -> tuple[str, float]:
    """Lines, arcs (half of them tangent to the move before: passed without a stop) and
    rapids in the XY plane, feeds up to 200 mm/min (above 120 clipped), a G64 P tolerance."""
    tol_mm = float(rng.choice([0.0005, 0.002, 0.01]))
    lines = [f"G21 G90 G17 G64 P{tol_mm}", "G0 X0 Y0 Z0"]
    x = y = 0.0
    heading = 0.0  # direction of the last move's end [rad]
    for _ in range(int(rng.integers(4, 9))):
        kind = rng.uniform()
        f = rng.uniform(20, 200)
        if kind < 0.55:
            nx, ny = x + rng.uniform(-2, 2), y + rng.uniform(-2, 2)
            heading = math.atan2(ny - y, nx - x)
            x, y = nx, ny
            lines.append(f"G1 X{x:.6f} Y{y:.6f} F{f:.1f}")
        elif kind < 0.85:
            r = rng.uniform(0.2, 1.5)
            sweep = rng.uniform(0.3, 5.0) * (1 if rng.uniform() < 0.5 else -1)
            if rng.uniform() < 0.5:  # tangent: the centre square to the heading
                ang = heading + math.copysign(math.pi / 2, sweep)
            else:
                ang = rng.uniform(0, 2 * math.pi)
            cx, cy = x + r * math.cos(ang), y + r * math.sin(ang)
            a1 = ang + math.pi + sweep
            ex, ey = cx + r * math.cos(a1), cy + r * math.sin(a1)
            g = "G3" if sweep > 0 else "G2"
            lines.append(f"{g} X{ex:.9f} Y{ey:.9f} I{cx - x:.9f} J{cy - y:.9f} F{f:.1f}")
            heading = a1 + math.copysign(math.pi / 2, sweep)
            x, y = ex, ey
        else:
            lines.append(f"G0 X{x + 0.5:.6f} Y{y:.6f}")
            x += 0.5
            heading = 0.0
    lines.append("M2")
    return "\n".join(lines) + "\n", tol_mm * 1e-3


@pytest.mark.parametrize("seed", range(12))
def test_random_programs_stay_within_tolerance_and_limits(seed: int) -> None:
    rng = np.random.default_rng(seed)
    text, tol = _random_program(rng)
    prog = parse_program(text, "random.ngc")
    rate = 2000.0
    tr = plan_program(prog, LIM, rate)
    k = np.arange(tr.n_ticks)
    pos, vel, acc, tan, speed = tr.sample(k)
    # every setpoint within the blend tolerance of the programmed path
    dist = np.min([p.distance(pos) for p in _programmed(prog.moves)], axis=0)
    assert dist.max() <= tol + 1e-12
    # speed, tangential acceleration and jerk along the path, centripetal acceleration
    assert np.all(np.linalg.norm(tan, axis=1) == pytest.approx(1.0, abs=1e-9))
    assert speed.max() <= LIM.rapid * SLACK
    a_t = np.einsum("ij,ij->i", acc, tan)
    a_n = np.linalg.norm(acc - a_t[:, None] * tan, axis=1)
    assert np.abs(a_t).max() <= LIM.acceleration * SLACK
    assert a_n.max() <= LIM.acceleration * SLACK
    piece, *_ = tr.path_state(k / rate)
    same = piece[1:] == piece[:-1]
    jerk = np.diff(a_t)[same] * rate
    assert np.abs(jerk).max() <= LIM.jerk * SLACK
    feed_moves = [m for m in prog.moves if m.kind != "rapid"]
    rapid_ticks = np.isin(tr.lines[piece], [m.line for m in prog.moves if m.kind == "rapid"])
    assert speed[~rapid_ticks].max() <= LIM.feed * SLACK
    assert feed_moves
    # the motion ends at rest at the programmed end point
    assert pos[-1] == pytest.approx(prog.moves[-1].end, abs=1e-12)
    assert speed[-1] == 0.0


def test_random_programs_pass_tangent_joins_without_stopping() -> None:
    """Across the seeds, some line-arc joins are tangent and passed at speed."""
    passed = 0
    for seed in range(12):
        text, _ = _random_program(np.random.default_rng(seed))
        prog = parse_program(text, "random.ngc")
        tr = plan_program(prog, LIM, 2000.0)
        arcs = np.isin(tr.lines, [m.line for m in prog.moves if m.kind == "arc"])
        # a programmed arc entered or left at speed (blends carry their lines' numbers)
        joins = (arcs[:-1] | arcs[1:]) & (tr.lines[:-1] != tr.lines[1:])
        passed += int(np.sum(joins & (tr.plan.v_end[:-1] > 0)))
    assert passed >= 3


def test_g61_and_sharp_turns_stop_at_rest() -> None:
    tr = _plan("G61 G1 X1 F60\nY1\nG64 P0.01 X0 Y1.001\nX1 Y1\n")  # 90 deg, then 180 deg
    v = tr.plan.v_start
    assert np.all(v == 0.0)  # G61 corner, then two near-reversals (> 120 deg) at rest


def test_g64_blend_rounds_the_corner_by_at_most_p() -> None:
    tr = _plan("G64 P0.002 G1 X1 F60\nY1\n")
    pos, *_ = tr.sample(np.arange(tr.n_ticks))
    corner = np.array([1e-3, 0, 0])
    dev_corner = np.linalg.norm(pos - corner, axis=1).min()
    assert dev_corner == pytest.approx(2e-6, rel=1e-3)  # the path passes P from the corner
    assert tr.plan.v_start[1] > 0.0  # and does not stop there
    # junction speed from the blend's geometry: v^2/R <= a and v^3/R^2 <= j (R = 4.83 um)
    r = 2e-6 * math.cos(math.pi / 4) / (1 - math.cos(math.pi / 4))
    assert tr.plan.v_peak[1] == pytest.approx(min(1e-3, math.sqrt(LIM.acceleration * r),
                                                  (LIM.jerk * r * r) ** (1 / 3)), rel=1e-9)


def test_arc_speed_respects_centripetal_limits_and_rapid_uses_rapid_feed() -> None:
    tr = _plan("F120\nG2 X0.2 Y0 I0.1 J0\nG0 X10\n")
    r = 1e-4
    vmax = min(2e-3, math.sqrt(LIM.acceleration * r), (LIM.jerk * r * r) ** (1 / 3))
    assert tr.plan.v_peak[0] == pytest.approx(vmax, rel=1e-9)
    assert tr.plan.v_peak[-1] == pytest.approx(LIM.rapid, rel=1e-12)


def test_feed_above_the_limit_is_clipped_with_a_warning() -> None:
    tr = _plan("G1 X5 F600\n")
    assert tr.plan.v_peak[0] == pytest.approx(LIM.feed)
    assert tr.warnings == ["t.ngc:1: F 600 mm/min is above the feed limit 120 mm/min: clipped"]


def test_dwell_holds_still_for_p_seconds() -> None:
    tr = _plan("G1 X1 F60\nG4 P0.25\nG1 X2\n")
    piece, s, v, *_ = tr.path_state(np.arange(tr.n_ticks) / 1000.0)
    held = piece == 1
    assert held.sum() == pytest.approx(250, abs=1)
    assert np.all(v[held] == 0.0)


def test_helix_rises_linearly_and_ends_on_its_end_point() -> None:
    tr = _plan("F60\nG3 X0 Y0 Z0.5 I1 J0 P2\n")
    pos, *_ = tr.sample(np.arange(tr.n_ticks))
    assert pos[-1] == pytest.approx([0, 0, 0.5e-3], abs=1e-12)
    rho = np.hypot(pos[:, 0] - 1e-3, pos[:, 1])
    assert rho == pytest.approx(1e-3, rel=1e-9)


def test_streaming_holds_one_chunk_and_matches_whole_arrays() -> None:
    tr = _plan("G1 X4 F60\nG2 X4 Y0 I-1 J0\n", rate=10_000.0)
    assert tr.n_ticks > 5 * CHUNK_TICKS
    ks = np.arange(0, tr.n_ticks, 997)
    rows = [tr.setpoint(int(k)) for k in range(tr.n_ticks)]
    assert len(tr._rows) <= CHUNK_TICKS  # only the current chunk is kept
    pos, vel, acc, tan, _ = tr.sample(ks)
    for i, k in enumerate(ks):
        assert rows[k][0] == tuple(pos[i])
        assert rows[k][3] == tuple(tan[i])
    assert tr.setpoint(tr.n_ticks + 5) == rows[-1]


def test_travel_check_is_on_the_planned_path_arcs_included() -> None:
    tr = _plan("F60\nG1 X10\nG2 X10 Y0 I5 J0\n")  # the circle reaches x = 20 mm
    tr.check_travel([-0.025] * 3, [0.025] * 3)
    with pytest.raises(ValueError, match=r"^t.ngc:3: motion leaves the travel limits: x reaches "
                                         r"20.000 mm > 15.000 mm$"):
        tr.check_travel([-0.015] * 3, [0.015] * 3)
