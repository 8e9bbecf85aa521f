"""QoS profiles of the contract topics (documented in docs/user-guide.md).

Every per-tick contract topic is published RELIABLE with TRANSIENT_LOCAL durability and a
KEEP_LAST history of 1000 samples; subscriptions are VOLATILE (below). Reliable: lockstep
needs every sample; transient-local: a transient-local subscriber that matches a moment
late still gets the first samples; depth 1000: a second of 1 kHz data in flight before
anything is dropped (lockstep has at most one tick in flight). The recorder subscribes with
KEEP_ALL.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["TICK_QOS", "LATCHED_QOS", "RECORDER_QOS", "LATCHED_RECORDER_QOS", "INPUT_QOS",
           "EVENT_INPUT_QOS", "READY_INPUT_QOS", "NEWEST_LATCHED_QOS", "reliable"]

_LATCHED, _VOLATILE = DurabilityPolicy.TRANSIENT_LOCAL, DurabilityPolicy.VOLATILE


def reliable(durability: DurabilityPolicy, depth: int | None) -> QoSProfile:
    """A RELIABLE profile keeping the last `depth` samples (None: KEEP_ALL)."""
    if depth is None:
        return QoSProfile(history=HistoryPolicy.KEEP_ALL,
                          reliability=ReliabilityPolicy.RELIABLE, durability=durability)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


TICK_QOS = reliable(_LATCHED, 1000)
LATCHED_QOS = reliable(_LATCHED, 10)
# Subscriptions are VOLATILE: they match any RELIABLE publisher, transient-local or not (a
# default-QoS rclpy publisher, `ros2 topic pub`); the plant waits until the graph is
# connected before tick 0, so no sample is published before its subscribers match.
INPUT_QOS = reliable(_VOLATILE, 1000)
EVENT_INPUT_QOS = reliable(_VOLATILE, 10)
RECORDER_QOS = reliable(_VOLATILE, None)
# The scenario string is published once when the plant starts, maybe before the recorder
# has matched: the recorder takes it latched.
LATCHED_RECORDER_QOS = reliable(_LATCHED, None)
# The plant's subscription to every node's readiness reports (mill/ready): KEEP_ALL. A
# KEEP_LAST reader history of a keyless topic is one queue for all its publishers, so the
# reports of a burst of changes while the plant is not yet spinning pushed out the only
# report of a node that had settled early, and the graph never started.
READY_INPUT_QOS = reliable(_LATCHED, None)
# The newest sample only, latched: a state a late joiner needs once (the viewer's paths).
NEWEST_LATCHED_QOS = reliable(_LATCHED, 1)
