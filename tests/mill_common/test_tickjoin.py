"""TickJoin: a tick is computed once, when all its inputs with that stamp have arrived."""

from __future__ import annotations

from mill_common.tickjoin import TickJoin


def test_complete_only_when_every_input_of_the_stamp_arrived():
    j = TickJoin(("y", "r", "c"))
    assert j.add(10, "y", 1.0) is None
    assert j.add(10, "r", 2.0) is None
    assert j.add(20, "y", 3.0) is None  # the next tick's input does not complete tick 10
    assert j.add(10, "c", 0.5) == {"y": 1.0, "r": 2.0, "c": 0.5}
    assert j.last_done == 10


def test_a_later_input_of_a_name_replaces_the_earlier_one():
    j = TickJoin(("y", "r"))
    j.add(5, "y", 1.0)
    j.add(5, "y", 9.0)
    assert j.add(5, "r", 0.0) == {"y": 9.0, "r": 0.0}


def test_stale_and_replayed_samples_are_dropped():
    j = TickJoin(("y", "r"))
    j.add(10, "y", 1.0)
    assert j.add(10, "r", 1.0) is not None
    # a transient-local replay of tick 10, or an older tick: never computed again
    assert j.add(10, "y", 1.0) is None and j.add(10, "r", 1.0) is None
    assert j.add(5, "y", 1.0) is None and j.add(5, "r", 1.0) is None
    assert j.last_done == 10
    assert j.add(11, "y", 2.0) is None
    assert j.add(11, "r", 3.0) == {"y": 2.0, "r": 3.0}


def test_completing_a_tick_discards_the_older_incomplete_ones():
    j = TickJoin(("y", "r"))
    j.add(1, "y", 1.0)  # tick 1 never completes (its r was lost)
    j.add(2, "y", 2.0)
    assert j.add(2, "r", 2.0) == {"y": 2.0, "r": 2.0}
    assert j.add(1, "r", 1.0) is None  # tick 1 is behind: dropped, not completed


def test_pending_ticks_are_bounded():
    j = TickJoin(("y", "r"), max_pending=3)
    for t in range(1, 6):
        assert j.add(t, "y", float(t)) is None
    # at most max_pending (+1 being filled) incomplete ticks kept: the oldest went first
    assert j.add(1, "r", 0.0) is None
    assert j.add(5, "r", 5.0) == {"y": 5.0, "r": 5.0}
