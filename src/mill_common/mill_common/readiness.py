"""The readiness handshake at start (pure): what a node reports on `mill/ready` and what the
plant checks before it samples tick 0.

A report is JSON text: the node's fully qualified name, and per resolved topic name the
matched count of each of its contract publishers (subscriptions matched) and input
subscriptions (publishers matched). The plant knows the plan's counts per topic
(`graph_endpoints`: publishers, subscriptions) and, from a plan, the names of the nodes that
report (`ready_nodes`); a node is ready when each of its publishers has matched at least the
plan's subscriptions of that topic and each input at least its publishers. A named plan
waits for those nodes' reports and checks only theirs (another node that reports cannot
stand in for a planned one); without names (nodes started by hand) the plant counts reports.
Until then the other nodes' samples could be lost or come late (a DDS match completes on
each side separately, one discovery announcement apart: about 3 s).
"""

from __future__ import annotations

import json
from collections.abc import Collection, Mapping

__all__ = ["ready_report", "parse_report", "unready", "qualified_names"]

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


def qualified_names(names: str, namespace: str) -> list[str]:
    """Node names (space-separated; relative ones in `namespace`) as fully qualified names,
    the form a report carries."""
    ns = namespace.rstrip("/")
    return [n if n.startswith("/") else f"{ns}/{n}" for n in names.split()]


def unready(reports: Mapping[str, dict], expected: Counts,
            nodes: int | Collection[str]) -> list[str]:
    """What keeps the graph from starting ([] = ready): `nodes` named (fully qualified): a
    named node's missing report, counted: fewer than `nodes` reports; and a reported count
    below the plan's (`expected`). Named, the reports of other nodes are not checked;
    topics outside the plan never are."""
    if isinstance(nodes, int):
        out = [f"{len(reports)} of {nodes} nodes reported"] if len(reports) < nodes else []
        checked = dict(reports)
    else:
        missing = [n for n in nodes if n not in reports]
        out = [f"no report from {', '.join(missing)}"] if missing else []
        checked = {n: reports[n] for n in nodes if n in reports}
    for node, r in sorted(checked.items()):
        for topic, got in sorted(r["publishes"].items()):
            want = expected.get(topic, (0, 0))[1]
            if got < want:
                out.append(f"{node}: {topic} matched {got} of {want} subscriptions")
        for topic, got in sorted(r["subscribes"].items()):
            want = expected.get(topic, (0, 0))[0]
            if got < want:
                out.append(f"{node}: {topic} matched {got} of {want} publishers")
    return out
