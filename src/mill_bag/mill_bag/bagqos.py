"""`offered_qos_profiles` of a bag's topics, as rosbag2 stores them in metadata.yaml.

rosbag2 records, per topic, the QoS profiles its publishers offer (from
`get_publishers_info_by_topic`), so that a replay offers the same. Discovery does not
announce history and depth (they read `unknown`, 0) and reports unset durations as
infinite. The recorder stores what it discovered (`discovered_qos`); offline bags store what
the graph's publishers offer (`contract_qos`, from `mill_common.contract.offered_qos`), so
both kinds of bag carry the same profiles.
"""

from __future__ import annotations

from typing import Any

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from mill_common import contract as c

__all__ = ["contract_qos", "discovered_qos", "INFINITE_NS"]

INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE, as discovery reports an unset duration


def _time(ns: int) -> QosTime:
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def contract_qos(topic: c.Topic) -> list[Qos]:
    """The profiles the graph's publishers of `topic` offer, as discovery reports them."""
    inf = _time(INFINITE_NS)
    return [Qos(QosHistory.UNKNOWN, 0, QosReliability[o.reliability.upper()],
                QosDurability[o.durability.upper()], inf, inf, QosLiveliness.AUTOMATIC, inf,
                False) for o in c.offered_qos(topic)]


def discovered_qos(profile: Any) -> Qos:
    """An rclpy `QoSProfile` (from `TopicEndpointInfo.qos_profile`) as a rosbags `Qos`."""
    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               _time(profile.deadline.nanoseconds), _time(profile.lifespan.nanoseconds),
               QosLiveliness(int(profile.liveliness)),
               _time(profile.liveliness_lease_duration.nanoseconds),
               bool(profile.avoid_ros_namespace_conventions))
