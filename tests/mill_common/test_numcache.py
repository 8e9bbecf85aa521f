"""The matrix-exponential cache: the same bits as scipy, stored once, never trusted blindly."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from mill_common import numcache
from mill_common.machine import load_machine_model


@pytest.fixture()
def cache(monkeypatch, tmp_path):
    monkeypatch.setenv("MILL_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _stiff() -> np.ndarray:
    """A ZOH augmented matrix of a stiff block (poles 1e-3 and 6e7 rad/s, 1 ms)."""
    a = np.array([[-1e-3, 0.0], [0.0, -6e7]]) * 1e-3
    m = np.zeros((3, 3))
    m[:2, :2], m[:2, 2] = a, [1e-3, 2e-3]
    return m


def test_a_cached_exponential_is_scipys_bit_for_bit(cache) -> None:
    m = _stiff()
    first = numcache.expm(m)
    assert numcache.expm_path(m).is_file()
    again = numcache.expm(m)
    want = scipy.linalg.expm(m)
    assert first.tobytes() == want.tobytes() and again.tobytes() == want.tobytes()
    assert len(list((cache / "expm").iterdir())) == 1  # no temporary file left


def test_a_damaged_entry_is_computed_again_and_replaced(cache) -> None:
    m = _stiff()
    path = numcache.expm_path(m)
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not an npy file")
    assert numcache.expm(m).tobytes() == scipy.linalg.expm(m).tobytes()
    assert np.load(path).tobytes() == scipy.linalg.expm(m).tobytes()


def test_an_entry_of_another_shape_is_not_used(cache) -> None:
    m = _stiff()
    path = numcache.expm_path(m)
    path.parent.mkdir(parents=True)
    np.save(path, np.eye(2))
    assert numcache.expm(m).tobytes() == scipy.linalg.expm(m).tobytes()


def test_an_unwritable_cache_only_means_computing(monkeypatch, tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache directory would be")
    monkeypatch.setenv("MILL_CACHE_DIR", str(blocker))
    m = _stiff()
    assert numcache.expm(m).tobytes() == scipy.linalg.expm(m).tobytes()


def test_the_plants_discretise_to_the_same_bits_with_or_without_the_cache(cache) -> None:
    for axis in load_machine_model().axes.values():
        cold = axis.discrete(1000.0)  # computed, then stored
        warm = axis.discrete(1000.0)  # read back
        assert len(cold.blocks) == len(warm.blocks) > 0
        for x, y in zip(cold.blocks, warm.blocks):
            assert all(p.tobytes() == q.tobytes() for p, q in zip((x.a, x.b, x.c),
                                                                   (y.a, y.b, y.c)))
    assert len(list((cache / "expm").iterdir())) >= 3
