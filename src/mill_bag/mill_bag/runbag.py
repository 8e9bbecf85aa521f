"""A whole run's arrays into a rosbag2 MCAP bag at array speed (the offline bag writer).

Every per-tick topic has a fixed CDR layout (`mill_common.wire`), so the run's messages are encoded
as numpy arrays, topic by topic, and written tick-major through `BagRecorder.write_ticks`:
the file is byte for byte the one the per-message writer makes (the scenario string first,
then per tick /joint_states, /mill/setpoint, /mill/contour_error, [/mill/cc_correction],
the three commands, /mill/disturbance, /mill/true_position; faults after their tick).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mill_bag.bagio import RunData
from mill_bag.recording import BagRecorder
from mill_common import contract as c
from mill_common.wire import Layout, fault_message, layout, string_message

__all__ = ["Encoded", "RunBagWriter", "write_run_bag", "tick_payloads"]


class Encoded:
    """A topic's messages of a run, encoded when written (into the interleaved records)."""

    def __init__(self, lay: Layout, fields: dict[str, np.ndarray]) -> None:
        self.layout = lay
        self.fields = fields
        self.size = lay.size

    def __getitem__(self, rows: slice) -> Encoded:
        return Encoded(self.layout, {k: v[rows] for k, v in self.fields.items()})

    def encode_into(self, times: np.ndarray, out: np.ndarray) -> None:
        self.layout.encode(times, out=out, **self.fields)

    def encode(self, times: np.ndarray) -> np.ndarray:
        """(n, size) uint8 wire bytes."""
        return self.layout.encode(times, **self.fields)


def tick_payloads(run: RunData) -> list[tuple[str, Encoded]]:
    """(topic, its messages) per per-tick topic, in write order."""
    acc = run.setpoint_acceleration
    if acc is None:
        raise ValueError("run has no setpoint acceleration (needed for /mill/setpoint)")

    def enc(topic: c.Topic, **fields: np.ndarray) -> tuple[str, Encoded]:
        lay = layout(topic.name)
        assert lay is not None
        return topic.name, Encoded(lay, fields)

    out = [enc(c.JOINT_STATES, position=run.measured),
           enc(c.SETPOINT, position=run.setpoint, velocity=run.setpoint_velocity,
               acceleration=acc, tangent=run.tangent),
           enc(c.CONTOUR_ERROR, tracking_error=run.tracking, contour_error=run.contour,
               magnitude=run.contour_magnitude)]
    if run.cc_correction is not None:
        out.append(enc(c.CC_CORRECTION, vector=run.cc_correction))
    for j, a in enumerate(c.AXES):
        out.append(enc(c.COMMANDS[a], effort=run.effort[:, j], saturated=run.saturated[:, j]))
    if run.disturbance is not None:
        out.append(enc(c.DISTURBANCE, vector=run.disturbance))
    if run.true_position is not None:
        out.append(enc(c.TRUE_POSITION, point=run.true_position))
    return out


class RunBagWriter:
    """The offline bag written chunk by chunk (consecutive RunData chunks of one run): the
    file is byte for byte the one `write_run_bag` makes of the whole run (chunks close where
    rosbags closes them, whatever the call sizes), with memory bounded by one chunk."""

    def __init__(self, path: str | Path, t0_ns: int, scenario_text: str, cross_coupled: bool,
                 simulated: bool) -> None:
        topics = c.tick_topics(cross_coupled, simulated) + [c.SCENARIO, c.FAULT]
        # the recorder node's writer; no periodic flushing needed for a file written at once
        self.bag = BagRecorder(path, topics, flush_period_s=1e9, flush_messages=2**62,
                               fsync="off")
        self.bag.write(c.SCENARIO.name, t0_ns, string_message(scenario_text))

    def write(self, run: RunData) -> None:
        """The next ticks of the run, each fault after its tick."""
        payloads = tick_payloads(run)
        stamps = np.asarray(run.stamps_ns, np.int64)
        k = 0
        for stamp, axis, code, detail in sorted(run.faults, key=lambda f: f[0]):
            end = int(np.searchsorted(stamps, stamp, side="right"))  # ticks up to the fault's
            if end > k:
                self.bag.write_ticks(stamps[k:end], [(tp, p[k:end]) for tp, p in payloads])
                k = end
            self.bag.write(c.FAULT.name, stamp, fault_message(stamp, axis, code, detail))
        if k < len(stamps):
            self.bag.write_ticks(stamps[k:], [(tp, p[k:]) for tp, p in payloads])

    def close(self) -> None:
        self.bag.close()

    def __enter__(self) -> RunBagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_run_bag(path: str | Path, run: RunData, t0_ns: int) -> None:
    """Write `run` as a rosbag2 MCAP directory at `path` (which must not exist); the
    scenario string is logged at `t0_ns`."""
    with RunBagWriter(path, t0_ns, run.scenario_text, run.cc_correction is not None,
                      run.true_position is not None) as bag:
        bag.write(run)
