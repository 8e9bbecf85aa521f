"""The output-error step's helpers: root pairing for the uncertainties, the ZOH basis."""

from __future__ import annotations

import numpy as np
import pytest

from mill_plant.ident_output_error import match_roots
from mill_plant.ident_zoh import REPEATED_RTOL, distinct_poles


def test_close_roots_are_paired_one_to_one():
    """Nearest-by-argmin would pair both references with -1.04 (and lose -1.5)."""
    ref = np.array([-1.0, -1.1])
    perturbed = np.array([-1.5, -1.04])
    nearest = perturbed[[int(np.argmin(np.abs(perturbed - q))) for q in ref]]
    assert list(nearest) == [-1.04, -1.04]  # the bug this pairing replaces
    assert list(match_roots(perturbed, ref)) == [-1.04, -1.5]


def test_pairing_follows_small_perturbations_in_any_order():
    rng = np.random.default_rng(4)
    for _ in range(50):
        ref = rng.normal(size=5) + 1j * rng.normal(size=5)
        spacing = min(abs(a - b) for i, a in enumerate(ref) for b in ref[i + 1:])
        moved = ref + 0.1 * spacing * np.exp(2j * np.pi * rng.random(5))
        assert np.array_equal(match_roots(rng.permutation(moved), ref), moved)


def test_a_reference_without_a_root_gets_nan():
    got = match_roots(np.array([-2.0]), np.array([-1.0, -2.1]))
    assert got[1] == -2.0 and np.isnan(got[0])


def test_repeated_poles_are_nudged_apart_and_pairs_kept_once():
    p = distinct_poles([-3.0, -3.0, -1 + 2j, -1 - 2j])
    assert len(p) == 3 and p[2] == -1 + 2j
    assert p[0] == -3.0 and p[1] != p[0]
    assert abs(p[1] - p[0]) == pytest.approx(3.0 * REPEATED_RTOL * 2, rel=1e-6)
    with pytest.raises(ValueError, match="conjugate pairs"):
        distinct_poles([-1 + 2j, -3.0])
