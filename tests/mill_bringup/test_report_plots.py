"""The report pages: every element present and labelled, checked on the figure objects, for a
thesis, a beyond and a part-program bag (short offline runs); the comparison page and
`millctl report --compare`; the geometry and signal helpers the pages rest on."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from mill_bag.bagio import read_run
from mill_cli import cli
from mill_sim.metrics import run_metrics
from mill_sim.part_table import part_of_run
from mill_sim.plots.compare import TABLE_COLUMNS, compare_figure
from mill_sim.plots.data import page_data
from mill_sim.plots.geometry import normal_errors, path_samples, plane_of
from mill_sim.plots.page import MEASURED_NOTE, TRUE_NOTE, page_figure
from mill_sim.plots.signal import (
    amplitude_spectrum,
    envelope,
    envelope_bins,
    nice_factor,
    peak_decimate,
)
from mill_sim.report import metrics_of_bag
from mill_sim.scenario import path_of_scenario_text, scenario_path

SCENARIOS = Path(scenario_path("thesis_hinf")).parent

SHORT_CIRCLE = {"type": "inclined_circle", "diameter_mm": 1, "inclination_deg": 45,
                "axis": "x", "start_mm": [0, 0, 0]}
SHORT_LIMITS = {"feed_mm_s": 4, "acceleration_mm_s2": 40, "jerk_mm_s3": 800}
SMALL_PART = """\
( a 0.6 mm circle in the YZ plane, as the chapter 4 programs but small and fast )
G21 G90 G19 G64 P0.001
S35000 M3
G0 X0.02 Y0 Z0
G1 X-0.05 F60
G2 Y0 Z0 J0.3 K0
G0 X0.02
M30
"""
PANELS = {"path_measured", "path_true", "figures", "error_x", "error_y", "error_z",
          "command_x", "command_y", "command_z", "contour_measured", "contour_true",
          "spectrum"}


def _shipped(name: str) -> dict[str, Any]:
    return yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())


def _write(tmp: Path, name: str, doc: dict[str, Any]) -> Path:
    p = tmp / f"{name}.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Three bags of short offline runs on a 1 mm inclined circle: the thesis H-inf (about
    1 s) and the beyond scheme under its 75 rad/s disturbance (6.3 s: enough cycles to bin
    its bands by the period); the chapter 4 circle cut's scenario on a 0.6 mm program (about
    2 s)."""
    from mill_cli.runs import run_scenario

    tmp = tmp_path_factory.mktemp("report_plots")
    thesis = {**_shipped("thesis_hinf"), "path": SHORT_CIRCLE, "limits": SHORT_LIMITS}
    beyond = {**_shipped("contour_best_disturbed"), "path": SHORT_CIRCLE,
              "limits": {**SHORT_LIMITS, "feed_mm_s": 0.5}}  # 6.3 s: 75 cycles of 75 rad/s
    part = tmp / "small.ngc"
    part.write_text(SMALL_PART)
    cut = _shipped("cut_circle_hinf")
    cut["path"] = {**cut["path"], "file": str(part)}
    out = {}
    for name, doc in (("thesis_short", thesis), ("beyond_short", beyond), ("cut_short", cut)):
        out[name] = tmp / "bags" / name
        run_scenario(str(_write(tmp, name, doc)), "offline", str(out[name]), plots=False)
    return out


@pytest.fixture(scope="module")
def pages(bags: dict[str, Path]) -> dict[str, tuple[Any, Any, dict[str, Any]]]:
    """Per bag: (figure, page data, metrics), the metrics as `millctl report` computes them."""
    out = {}
    for name, bag in bags.items():
        run, m = metrics_of_bag(bag)
        out[name] = (page_figure(run, m), page_data(run, m), m)
    return out


def _axes(fig: Any) -> dict[str, Any]:
    return {ax.get_label(): ax for ax in fig.axes if ax.get_label()}


def _legend(ax: Any) -> list[str]:
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg is not None else []


def _texts(ax: Any) -> list[str]:
    return [t.get_text() for t in ax.texts]


@pytest.mark.parametrize("name", ["thesis_short", "beyond_short", "cut_short"])
def test_every_panel_exists_and_is_labelled(pages: dict, name: str) -> None:
    fig, _, _ = pages[name]
    axes = _axes(fig)
    assert PANELS <= set(axes)
    for key in ("error_x", "error_y", "error_z", "command_x", "command_y", "command_z",
                "contour_measured", "contour_true"):
        ax = axes[key]
        assert ax.get_xlabel().startswith("time [s]")
        assert re.search(r"\[(um|V)\]$", ax.get_ylabel()), (key, ax.get_ylabel())
        assert ax.get_title() and _legend(ax)
    for a in "xyz":
        assert axes[f"error_{a}"].get_ylabel() == f"E{a} [um]"
        assert _legend(axes[f"error_{a}"]) == [f"E{a} (encoder)"]
        assert axes[f"command_{a}"].get_ylabel() == f"u{a} [V]"
    assert _legend(axes["contour_measured"]) == ["Ec tangent line (encoder)",
                                                 "distance to the path, measured (encoder)"]
    assert _legend(axes["contour_true"]) == ["distance to the path, true"]
    page_text = [t.get_text() for t in fig.texts]
    assert MEASURED_NOTE + "\n" + TRUE_NOTE in page_text
    assert "/joint_states" in MEASURED_NOTE and "/mill/true_position" in TRUE_NOTE


@pytest.mark.parametrize("name", ["thesis_short", "beyond_short", "cut_short"])
def test_path_panels_name_the_positions_and_state_the_magnification(
        pages: dict, name: str) -> None:
    fig, d, _ = pages[name]
    axes = _axes(fig)
    for key, label, topic in (("measured", "measured (encoder)", "/joint_states"),
                              ("true", "true", "/mill/true_position")):
        ax = axes[f"path_{key}"]
        factor = d.position(key).factor
        assert factor >= 1
        assert _legend(ax) == ["desired path", "start", f"{label}, error x {factor}"]
        assert topic in ax.get_title() and f"normal error x {factor}" in ax.get_title()
        marks = [t for t in ax.texts if t.get_gid() == "factor"]
        assert [t.get_text() for t in marks] == [f"error x {factor}"]
        # the magnified curve: foot + factor x the in-plane error, in plane coordinates
        (curve,) = [ln for ln in ax.get_lines() if ln.get_label().startswith(label + ",")]
        uv = np.column_stack(curve.get_data())
        err = d.position(key).errors
        full = err.magnified_uv(d.plane, factor) * 1e3
        ok = np.all(np.isfinite(full), axis=1)
        assert set(map(tuple, np.round(uv, 9))) <= set(map(tuple, np.round(full[ok], 9)))
    assert axes["path_measured"].get_xlabel().endswith("[mm]")
    assert axes["path_measured"].get_ylabel().endswith("[mm]")


def test_inclined_circle_is_drawn_in_its_own_plane(pages: dict) -> None:
    """The 45 deg circle about X: u along X, v along (0, 0.707, 0.707), normal across;
    the desired path in the panel is a circle of the programmed diameter, not a line."""
    fig, d, _ = pages["thesis_short"]
    s = math.sqrt(0.5)
    np.testing.assert_allclose(d.plane.e1, [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(d.plane.e2, [0, s, s], atol=1e-9)
    np.testing.assert_allclose(d.plane.n, [0, -s, s], atol=1e-9)
    ax = _axes(fig)["path_measured"]
    assert ax.get_xlabel() == "u (along X) [mm]"
    assert ax.get_ylabel() == "v (along (0, 0.707, 0.707)) [mm]"
    (desired,) = [ln for ln in ax.get_lines() if ln.get_label() == "desired path"]
    u, v = desired.get_data()
    assert np.ptp(u) == pytest.approx(1.0, rel=1e-3)  # mm
    assert np.ptp(v) == pytest.approx(1.0, rel=1e-3)  # edge-on it would be 0.707 x 0


def test_part_program_is_drawn_in_the_program_plane(pages: dict) -> None:
    fig, d, _ = pages["cut_short"]
    assert (d.plane.u_label, d.plane.v_label) == ("Y", "Z")
    np.testing.assert_allclose(d.plane.n, [1, 0, 0])
    ax = _axes(fig)["path_measured"]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("Y [mm]", "Z [mm]")


@pytest.mark.parametrize("name", ["thesis_short", "beyond_short", "cut_short"])
def test_normal_error_is_the_distance_to_the_path(bags: dict, name: str) -> None:
    """The foot-point errors the panels draw agree with the path's exact distance (what the
    metrics use) to a nanometre."""
    run = read_run(bags[name])
    curve = path_of_scenario_text(run.scenario_text)
    err = normal_errors(run.measured, path_samples(curve))
    np.testing.assert_allclose(err.distance, curve.distance(run.measured), atol=1e-9)


@pytest.mark.parametrize("name", ["thesis_short", "beyond_short", "cut_short"])
def test_saturation_share_on_the_page_is_the_bags(bags: dict, pages: dict, name: str) -> None:
    fig, d, _ = pages[name]
    run = read_run(bags[name])
    sat = run_metrics(run, None)["saturation_percent"]
    axes = _axes(fig)
    for a in "xyz":
        title = axes[f"command_{a}"].get_title()
        shown = float(re.search(r"saturated ([\d.]+) % of ticks", title).group(1))
        assert shown == pytest.approx(sat[a], abs=0.05)
        assert f"{sat[a]:.1f} %" in title
        limits = [ln for ln in axes[f"command_{a}"].get_lines()
                  if ln.get_label().startswith("amplifier limit")]
        assert len(limits) == 1 and limits[0].get_ydata()[0] == pytest.approx(10.0)
    if name == "beyond_short":  # Z cannot cancel 100 um at 75 rad/s within 10 V
        assert sat["z"] > 5.0


def test_bands_of_an_oscillation_are_binned_by_its_period(pages: dict) -> None:
    """The thesis errors are smooth: one bin per pixel column; the beyond run's true contour
    error oscillates at the 75 rad/s disturbance (the distance: twice that, 24 Hz), 150
    periods in about 700 columns, which per column would draw as a serrated band: one bin
    per period."""
    axes = _axes(pages["thesis_short"][0])
    assert axes["error_x"].get_xlabel() == "time [s]"
    assert [c.get_gid() for c in axes["error_x"].collections] in ([], ["envelope 1 px"])
    ax = _axes(pages["beyond_short"][0])["contour_true"]
    (gid,) = [c.get_gid() for c in ax.collections]
    ms = float(gid.split()[1])
    period = 1e3 * math.pi / 75  # half the disturbance's period [ms]
    assert period <= ms <= 1.25 * period
    assert ax.get_xlabel() == f"time [s]   (bands: min/max per {gid.split()[1]} ms, a period " \
        "of the oscillation)"


def test_beyond_spectrum_marks_the_disturbance_tone_at_its_peak(pages: dict) -> None:
    fig, d, _ = pages["beyond_short"]
    ax = _axes(fig)["spectrum"]
    assert ax.get_xlabel().startswith("frequency [Hz]")
    assert ax.get_ylabel() == "amplitude [um]"
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    hz = 75 / (2 * math.pi)
    tones = [ln for ln in ax.get_lines() if ln.get_gid() == "tone"]
    assert [ln.get_xdata()[0] for ln in tones] == [pytest.approx(hz)]
    assert any("disturbance 11.94 Hz (75 rad/s), x y z" in t for t in _texts(ax))
    assert set(_legend(ax)) == {"Ex (encoder)", "Ey (encoder)", "Ez (encoder)",
                                "contour error, measured (encoder)", "contour error, true"}
    # the true contour error (the plant moved by -d) peaks at the tone, about 100 um x the
    # disturbance's part across the path
    f, a = d.position("true").spectrum
    above = f > 3.0
    assert f[above][np.argmax(a[above])] == pytest.approx(hz, abs=1.5)
    assert a[above].max() > 30.0


def test_cut_spectrum_marks_the_aliased_tooth_passing(pages: dict) -> None:
    fig, _, _ = pages["cut_short"]
    ax = _axes(fig)["spectrum"]
    tones = [ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_gid() == "tone"]
    assert tones == [pytest.approx(2 * 35000 / 60 - 1000, abs=1e-6)]  # 1166.7 Hz -> 166.7
    assert any("tooth passing 1166.7 Hz, aliased to 166.7 Hz" in t for t in _texts(ax))


def test_thesis_spectrum_has_no_tone(pages: dict) -> None:
    fig, _, _ = pages["thesis_short"]
    ax = _axes(fig)["spectrum"]
    assert not [ln for ln in ax.get_lines() if ln.get_gid() == "tone"]


def test_part_figures_are_on_the_page(bags: dict, pages: dict) -> None:
    fig, _, m = pages["cut_short"]
    run = read_run(bags["cut_short"])
    part = part_of_run(run, run.scenario_text)
    assert part is not None and part["kind"] == "circle"
    (text,) = _texts(_axes(fig)["figures"])
    assert "part: circle (true tool position)" in text
    assert f"diameter {part['diameter_um']:.2f} um, error " \
           f"{part['diameter_error_percent']:.3f} %" in text
    assert f"roundness {part['roundness_um']:.2f} um" in text
    assert f"inner {part['inner_edge_diameter_um']:.2f}" in text
    assert "part:" not in _texts(_axes(pages["thesis_short"][0])["figures"])[0]


def test_figures_panel_holds_the_rms_of_the_bag(pages: dict) -> None:
    fig, _, m = pages["beyond_short"]
    (text,) = _texts(_axes(fig)["figures"])
    for label, key in (("Ex (encoder)", "x"), ("Ec distance to path (true)", "true_contour")):
        row = next(line for line in text.splitlines() if line.startswith(label))
        assert row.split()[-2:] == [f"{m['rms_um'][key]:.2f}", f"{m['max_um'][key]:.2f}"]
    assert "sinusoid 100 um at 75 rad/s (11.94 Hz) on x y z" in text.replace("\n  ", " ")


def test_a_bag_without_ground_truth_says_so(bags: dict) -> None:
    run, m = metrics_of_bag(bags["thesis_short"])
    fig = page_figure(replace(run, true_position=None), m)
    axes = _axes(fig)
    assert "no /mill/true_position in this bag" in "\n".join(_texts(axes["path_true"]))
    assert axes["path_true"].get_title() == "true position: not in this bag"
    assert "contour error, true" not in " ".join(_legend(axes["spectrum"]))


def test_oscillation_bands_are_envelopes_without_moire() -> None:
    """A 12 Hz tone of 10 s in 700 columns (5.8 columns per period): one bin per period,
    each holding the full +-A; a slow signal keeps one bin per column."""
    t = np.arange(10_000) / 1000.0
    amp = 1.0 + 0.5 * np.sin(2 * np.pi * 0.1 * t)  # a slowly varying amplitude
    y = amp * np.sin(2 * np.pi * 12.0 * t)
    n = envelope_bins(t, y, 700)
    assert 1 / 12.0 <= 10.0 / n <= 1.05 / 12.0  # a bin spans one period (just over)
    tc, lo, hi = envelope(t, y, n)
    period_amp = np.interp(tc, t, amp)
    np.testing.assert_allclose(hi, period_amp, atol=0.05)  # the envelope, not the wave
    np.testing.assert_allclose(lo, -period_amp, atol=0.05)
    slow = np.sin(2 * np.pi * 0.2 * t)
    assert envelope_bins(t, slow, 700) == 700
    fast = np.sin(2 * np.pi * 211.7 * t)  # 3 periods in a column: about the full range in each
    assert envelope_bins(t, fast, 700) == 700
    _, lo, hi = envelope(t, fast, 700)
    assert np.all(hi > 0.95) and np.all(lo < -0.95)


def test_amplitude_spectrum_reads_a_sinusoids_amplitude() -> None:
    t = np.arange(8000) / 1000.0
    x = 3.0 * np.sin(2 * np.pi * 12.5 * t) + 0.5
    f, a = amplitude_spectrum(x, 1000.0)
    assert f[np.argmax(a)] == pytest.approx(12.5)
    assert a.max() == pytest.approx(3.0, rel=1e-3)
    fd, ad = peak_decimate(f, a, 100)
    assert len(fd) <= 100 and ad.max() == a.max()


def test_magnification_is_1_2_5_and_fits_the_path() -> None:
    e = np.full(100, 10e-6)
    assert nice_factor(e, 5e-3) == 100  # 10 um x 100 = 1 mm = 20 % of 5 mm
    assert nice_factor(e, 4e-3) == 50
    assert nice_factor(np.full(100, 2e-3), 5e-3) == 1
    assert nice_factor(np.zeros(10), 5e-3) == 1


def test_plane_of_a_program_leaves_out_its_plunges() -> None:
    th = np.linspace(0, 2 * np.pi, 400)
    circle = np.column_stack([np.full_like(th, -1e-4), 1e-3 * np.cos(th), 1e-3 * np.sin(th)])
    plunge = np.column_stack([np.linspace(5e-5, -1e-4, 50), np.full(50, 1e-3), np.zeros(50)])
    pts = np.vstack([plunge, circle])
    tan = np.gradient(pts, axis=0)
    tan /= np.linalg.norm(tan, axis=1)[:, None]
    plane = plane_of(pts, tan)
    assert (plane.u_label, plane.v_label) == ("Y", "Z")
    assert plane.describe() == "the path's plane Y-Z (normal (1, 0, 0))"


def test_report_compare_writes_pages_and_keeps_the_json(
        bags: dict, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    names = ["thesis_short", "beyond_short"]
    args = [str(bags[n]) for n in names]
    assert cli.main(["report", *args, "--json", "--no-plots"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert cli.main(["report", *args, "--json", "--compare"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out) == plain  # the JSON contract does not change
    parent = bags[names[0]].parent
    for n in names:
        for ext in ("png", "svg"):
            assert (bags[n] / "plots" / f"{n}.{ext}").stat().st_size > 10_000
    assert (parent / "compare.png").stat().st_size > 10_000
    assert (parent / "compare.svg").stat().st_size > 10_000
    assert f"comparison: {parent / 'compare.png'}" in out.err
    mine = tmp_path / "mine.png"
    assert cli.main(["report", *args, "--compare", "--no-plots", "--compare-out",
                     str(mine)]) == 0
    assert mine.is_file() and mine.with_suffix(".svg").is_file()


@pytest.mark.parametrize(("extra", "message"), [
    (["--compare"], "millctl: error: --compare needs two or more bags"),
    (["--compare-out", "x.png"], "millctl: error: --compare-out needs --compare"),
])
def test_report_compare_refusals(bags: dict, capsys: pytest.CaptureFixture, extra: list[str],
                                 message: str) -> None:
    assert cli.main(["report", str(bags["thesis_short"]), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err == message


def test_compare_page_overlays_and_tabulates(bags: dict) -> None:
    runs = [metrics_of_bag(b) for b in bags.values()]
    fig = compare_figure(runs)
    axes = _axes(fig)
    assert {"table", "contour_measured", "contour_true", "error_x", "error_y", "error_z",
            "spectrum_measured", "spectrum_true"} <= set(axes)
    labels = [m["scenario"] for _, m in runs]
    for key in ("contour_measured", "contour_true", "error_x", "spectrum_measured"):
        assert _legend(axes[key]) == labels
    table = axes["table"].tables[0]
    cells = table.get_celld()
    head = [cells[0, c].get_text().get_text() for c in range(len(TABLE_COLUMNS) + 4)]
    assert head[:4] == ["bag", "Ex", "Ey", "Ez"] and head[-1] == "sat z %"
    for r, (_, m) in enumerate(runs, start=1):
        assert cells[r, 0].get_text().get_text() == m["scenario"]
        for c, (_, key) in enumerate(TABLE_COLUMNS, start=1):
            assert cells[r, c].get_text().get_text() == f"{m['rms_um'][key]:.2f}"
    tones = {round(ln.get_xdata()[0], 3) for ln in axes["spectrum_true"].get_lines()
             if ln.get_gid() == "tone"}
    assert tones == {round(75 / (2 * math.pi), 3), round(2 * 35000 / 60 - 1000, 3)}
