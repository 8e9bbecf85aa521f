"""The readiness handshake at start (pure): what a node reports on `mill/ready` and what the
plant checks before it samples tick 0.

A report is JSON text: the node's fully qualified name, and per resolved topic name the
matched count of each of its contract publishers (subscriptions matched) and input
subscriptions (publishers matched). The plant knows the plan's counts per topic
(`graph_endpoints`: publishers, subscriptions); a node is ready when each of its publishers
has matched at least the plan's subscriptions of that topic and each input at least its
publishers. Until then the other nodes' samples could be lost or come late (a DDS match
completes on each side separately, one discovery announcement apart: about 3 s).
"""

from __future__ import annotations

import json
from collections.abc import Mapping

__all__ = ["ready_report", "parse_report", "unready"]

Counts = Mapping[str, tuple[int, int]]  # resolved topic -> (publishers, subscriptions)


def ready_report(node: str, publishes: Mapping[str, int], subscribes: Mapping[str, int]) -> str:
    """The report text of `node`: matched subscriptions per published topic, matched
    publishers per input topic."""
    return json.dumps({"node": node, "publishes": dict(publishes),
                       "subscribes": dict(subscribes)}, sort_keys=True)


def parse_report(text: str) -> dict | None:
    """A report as a dict, or None for text that is not one (a foreign publisher)."""
    try:
        doc = json.loads(text)
    except ValueError:
        return None
    if not (isinstance(doc, dict) and isinstance(doc.get("node"), str)
            and isinstance(doc.get("publishes"), dict)
            and isinstance(doc.get("subscribes"), dict)):
        return None
    return doc


def unready(reports: Mapping[str, dict], expected: Counts, nodes: int) -> list[str]:
    """What keeps the graph from starting ([] = ready): fewer than `nodes` reports, or a
    reported count below the plan's (`expected`); topics outside the plan are not checked."""
    out = [f"{len(reports)} of {nodes} nodes reported"] if len(reports) < nodes else []
    for node, r in sorted(reports.items()):
        for topic, got in sorted(r["publishes"].items()):
            want = expected.get(topic, (0, 0))[1]
            if got < want:
                out.append(f"{node}: {topic} matched {got} of {want} subscriptions")
        for topic, got in sorted(r["subscribes"].items()):
            want = expected.get(topic, (0, 0))[0]
            if got < want:
                out.append(f"{node}: {topic} matched {got} of {want} publishers")
    return out
