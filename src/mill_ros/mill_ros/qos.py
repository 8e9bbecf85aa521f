"""QoS profiles of the contract topics (documented in the README).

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
           "EVENT_INPUT_QOS"]

TICK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Subscriptions are VOLATILE: they match any RELIABLE publisher, transient-local or not (a
# default-QoS rclpy publisher, `ros2 topic pub`); the plant waits until the graph is
# connected before tick 0, so no sample is published before its subscribers match.
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
EVENT_INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
RECORDER_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
# The scenario string is published once when the plant starts, maybe before the recorder
# has matched: the recorder takes it latched.
LATCHED_RECORDER_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                  reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
