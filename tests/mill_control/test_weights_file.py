"""Weight files for `millctl synth`: the source's parameters and explicit weights."""

from __future__ import annotations

import re

import pytest

from mill_common.config import ConfigError
from mill_control.synthesis import Weights
from mill_control.weights_file import load_weights_file, weights_path


def test_shipped_thesis_weights():
    w = load_weights_file("thesis_weights")
    assert sorted(w) == ["x", "y", "z"]
    # X: Ws = (s/M + w0)/(s + w0 A) = (0.5 s + 160)/(s + 1.6), W2 = 1/(10 V),
    # Wt = (s + w0_t/M)/(A s + w0_t) = (s + 80)/(0.01 s + 160)
    assert w["x"].weights.ws == ((0.5, 160.0), (1.0, 1.6))
    assert w["x"].weights.w2 == ((0.1,), (1.0,))
    assert w["x"].weights.wt == ((1.0, 80.0), (0.01, 160.0))
    assert w["x"].gamma_factor == 1.0015  # the file's default
    # Y: w0 150 in Ws, w0_t 180 in Wt, its own gamma factor
    assert w["y"].weights.ws == ((0.5, 150.0), (1.0, 0.15))
    assert w["y"].weights.wt == ((1.0, 90.0), (0.001, 180.0))
    assert w["y"].gamma_factor == 1.43
    assert w["z"].gamma_factor == 1.00152
    assert weights_path("thesis_weights") == weights_path("thesis_weights.yaml")


def test_explicit_weights_and_defaults(tmp_path):
    f = tmp_path / "w.yaml"
    f.write_text("axes:\n  z:\n    ws: {num: [1, 10], den: [1, 0.1]}\n    w2: 0.2\n"
                 "    wt: {num: [1, 0], den: [0.001, 1000]}\n")
    w = load_weights_file(str(f))
    assert list(w) == ["z"]
    assert w["z"].weights == Weights.from_tf(((1, 10), (1, 0.1)), 0.2, ((1, 0), (0.001, 1000)))
    assert w["z"].gamma_factor == 1.002  # the default when the file gives none


@pytest.mark.parametrize(("text", "message"), [
    ("axes: {}\n", "w.yaml.axes: no axis given (x, y, z)"),
    ("axes:\n  x: {A: 0.01, M: 2, w0: 160, max_control_v: 10, w00: 1}\n",
     "w.yaml.axes.x.w00: unknown key"),
    ("axes:\n  x: {A: 0.01, M: 2, w0: 160, max_control: 10}\n",
     "w.yaml.axes.x.max_control: state the unit in the key"),
    ("axes:\n  x: {A: -1, M: 2, w0: 160, max_control_v: 10}\n", "w.yaml.axes.x.A: must be > 0"),
    ("gamma_factor: 0.9\naxes:\n  x: {A: 0.01, M: 2, w0: 160, max_control_v: 10}\n",
     "w.yaml.gamma_factor: must be >= 1"),
    ("axes:\n  x:\n    ws: {num: [1, 2, 3], den: [1, 1]}\n    w2: 1\n"
     "    wt: {num: [1], den: [1]}\n", "w.yaml.axes.x: weight must be proper"),
])
def test_bad_weight_files_are_refused_with_the_key(tmp_path, text, message):
    f = tmp_path / "w.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match="^" + re.escape(message)):
        load_weights_file(str(f))
