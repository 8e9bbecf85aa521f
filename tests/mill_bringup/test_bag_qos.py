"""Offline bags store the QoS profiles the graph offers, in rosbag2's metadata form."""

from __future__ import annotations

import yaml

from mill_bag.bagqos import INFINITE_NS
from mill_bag.recording import BagRecorder
from mill_common import contract as c

INF = {"sec": INFINITE_NS // 10**9, "nsec": INFINITE_NS % 10**9}


def test_contract_topics_get_the_offered_profiles_and_others_none(tmp_path):
    with BagRecorder(tmp_path / "b", [c.JOINT_STATES, c.CLOCK, c.ESTOP, c.SCENARIO]) as bag:
        bag.add_topic("/other", "std_msgs/msg/String")
    meta = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]}
    latched = {"history": "unknown", "depth": 0, "reliability": "reliable",
               "durability": "transient_local", "deadline": INF, "lifespan": INF,
               "liveliness": "automatic", "liveliness_lease_duration": INF,
               "avoid_ros_namespace_conventions": False}
    assert qos["/joint_states"] == [latched] and qos["/mill/scenario"] == [latched]
    assert qos["/clock"] == [{**latched, "durability": "volatile"}]
    assert qos["/mill/estop"] == [] and qos["/other"] == []
    assert INF == {"sec": 9223372036, "nsec": 854775807}
