"""The bounded-memory latency histogram (mill_common.latency) against sorted-list ranks."""

import math
import random

import pytest

from mill_common.diagnostics import percentile
from mill_common.latency import Histogram


def test_percentiles_are_the_rank_percentiles_of_the_durations_to_one_bin():
    rng = random.Random(4)
    values = [rng.lognormvariate(-8.5, 0.8) for _ in range(20_000)] + [0.35, 0.2]
    h = Histogram()
    for v in values:
        h.add(v)
    ranked = sorted(values)
    for q in (0.0, 0.5, 0.9, 0.99, 0.999):
        exact = percentile(ranked, q)
        assert exact <= h.percentile(q) <= exact + 1e-6 + 1e-15, q
    assert h.count == len(values) and h.max_s == 0.35
    assert h.percentile(1.0) == 0.35  # in the overflow bin (>= 0.1 s): the largest itself


def test_empty_and_bad_histograms():
    assert math.isnan(Histogram().percentile(0.5))
    h = Histogram()
    h.add(-1e-3)  # a clock step backwards counts as 0
    assert h.percentile(0.5) == 0.0 and h.count == 1
    with pytest.raises(ValueError):
        Histogram(resolution_s=0.0)
