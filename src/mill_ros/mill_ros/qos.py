"""QoS profiles of the contract topics (documented in the README).

Every per-tick contract topic is RELIABLE with TRANSIENT_LOCAL durability and a KEEP_LAST
history of 1000 samples. Reliable: lockstep needs every sample; transient-local: a subscriber
that matches a moment after the first sample still gets it; depth 1000: a second of 1 kHz
data in flight before anything is dropped (lockstep has at most one tick in flight). The
recorder subscribes with KEEP_ALL.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["TICK_QOS", "LATCHED_QOS", "RECORDER_QOS"]

TICK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
RECORDER_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
