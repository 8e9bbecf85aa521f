"""Fixed CDR layouts of the contract's per-tick messages: numpy arrays <-> wire bytes.

Within one run every per-tick message type has a fixed serialized form: the frame id is
`machine`, the JointState names are x, y, z and the arrays have three elements, so a
message is a constant template with the stamp and a few float64 / bool fields at fixed
offsets. A `Layout` is built from the CDR rules (XCDR1 little endian, what rclpy publishes
and rosbags writes, padded to the wire form; tests check it against rosbags' serializer).
`encode` writes N messages at once as an (N, size) uint8 array; `decode` reads them back
and checks every template byte, so a message of another shape (other names, frame id,
lengths) is refused, never misread.

Units as on the topics (m, m/s, V); stamps in integer ns.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Any

import numpy as np

from mill_common import contract as c

__all__ = ["Layout", "layout", "layouts", "LayoutMismatch", "string_message", "fault_message",
           "stamp_of"]

class LayoutMismatch(ValueError):
    """Serialized messages that do not have the fixed layout."""


@dataclass(frozen=True)
class Layout:
    """One message type's fixed wire form: `size` bytes, stamp at byte 4, fields at offsets."""

    msgtype: str
    template: bytes  # the message with stamp 0 and every field 0 / False
    fields: dict[str, tuple[int, int, str]]  # name -> (byte offset, count, 'f8' | 'b1')

    @property
    def size(self) -> int:
        return len(self.template)

    @property
    def dtype(self) -> np.dtype:
        names: list[str] = ["sec", "nanosec"]
        formats: list[Any] = ["<i4", "<u4"]
        offsets = [4, 8]
        for name, (off, count, kind) in self.fields.items():
            names.append(name)
            formats.append(("<f8", (count,)) if kind == "f8" else "u1")
            offsets.append(off)
        return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                         "itemsize": self.size})

    def _segments(self) -> tuple[str, list[tuple[str, bytes | str | None]]]:
        """One struct format for the whole message and its items in order: ('const',
        bytes) for template bytes, ('stamp', None) for sec+nanosec, ('field', name)."""
        items: list[tuple[int, int, str, str | None, int]] = [(4, 8, "iI", None, 2)]
        for name, (off, count, kind) in self.fields.items():
            width = 8 * count if kind == "f8" else 1
            items.append((off, width, f"{count}d" if kind == "f8" else "?", name, count))
        items.sort()
        fmt, pos = "<", 0
        order: list[tuple[str, bytes | str | None]] = []
        for off, width, code, fname, _ in items:
            if off > pos:
                fmt += f"{off - pos}s"
                order.append(("const", self.template[pos:off]))
            fmt += code
            order.append(("stamp", None) if fname is None else ("field", fname))
            pos = off + width
        if pos < self.size:
            fmt += f"{self.size - pos}s"
            order.append(("const", self.template[pos:]))
        return fmt, order

    def packer(self, *names: str) -> Callable[..., bytes]:
        """`pack(t_ns, *values) -> bytes` of one message: the values of the fields `names`
        (default: all, in layout order) flattened (a Vector3 field takes three floats)."""
        fmt, order = self._segments()
        names = names or tuple(self.fields)
        counts = {n: self.fields[n][1] for n in names}
        if set(names) != set(self.fields):
            raise ValueError(f"{self.msgtype}: pack needs every field {sorted(self.fields)}")
        starts: dict[str, int] = {}
        i = 0
        for n in names:
            starts[n] = i
            i += counts[n]
        args: list[str] = []
        consts: dict[str, Any] = {}
        for kind, what in order:
            if kind == "const":
                consts[f"c{len(consts)}"] = what
                args.append(f"c{len(consts) - 1}")
            elif kind == "stamp":
                args += ["t // 1000000000", "t % 1000000000"]
            else:
                field = str(what)
                args += [f"v[{starts[field] + j}]" for j in range(counts[field])]
        src = f"def pack(t, *v):\n    return _s({', '.join(args)})\n"
        env: dict[str, Any] = {"_s": struct.Struct(fmt).pack, **consts}
        exec(compile(src, f"<pack {self.msgtype}>", "exec"), env)  # generated above, not user input
        pack: Callable[..., bytes] = env["pack"]
        return pack

    def unpacker(self, *names: str) -> Callable[[bytes], tuple]:
        """`unpack(data) -> (t_ns, *values)`: the stamp and the given fields' values
        (flattened) of one serialized message; checks the size and encapsulation only (a
        subscriber's fixed-type topic), not every template byte."""
        names = names or tuple(self.fields)
        parts = ["<"]
        pos = 4
        offsets: list[tuple[int, str, str | None]] = sorted([(4, "iI", None)] + [
            (self.fields[n][0], f"{self.fields[n][1]}d" if self.fields[n][2] == "f8" else "?",
             n) for n in names])
        for off, code, _name in offsets:
            if off > pos:
                parts.append(f"{off - pos}x")
            parts.append(code)
            pos = off + (8 if _name is None else struct.calcsize("<" + code))
        fmt = "".join(parts)
        st = struct.Struct(fmt)
        size = self.size
        msgtype = self.msgtype
        order = [n for _, _, n in offsets if n is not None]
        if tuple(order) != tuple(names):
            raise ValueError(f"{msgtype}: unpack fields in layout order: {order}")

        def unpack(data: bytes) -> tuple:
            if len(data) < size - 3 or data[:2] != b"\x00\x01":
                raise LayoutMismatch(f"{msgtype}: {len(data)} bytes, not the fixed layout")
            sec, nsec, *vals = st.unpack_from(data, 4)
            return (sec * 1_000_000_000 + nsec, *vals)

        return unpack

    def _constant_mask(self) -> np.ndarray:
        mask = np.ones(self.size, bool)
        mask[4:12] = False
        for off, count, kind in self.fields.values():
            mask[off:off + (8 * count if kind == "f8" else 1)] = False
        return mask

    def encode(self, stamps_ns: np.ndarray, out: np.ndarray | None = None,
               **values: np.ndarray) -> np.ndarray:
        """(N, size) uint8: message k stamped stamps_ns[k] with each field's row k.

        Every field must be given: float fields as (N, count) or (N,) arrays, bool fields
        as (N,) arrays. `out`: an (N, size) uint8 view (rows contiguous) to write into.
        """
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        n = len(stamps)
        if set(values) != set(self.fields):
            raise ValueError(f"{self.msgtype}: fields {sorted(values)} given, "
                             f"{sorted(self.fields)} needed")
        if out is None:
            out = np.empty((n, self.size), np.uint8)
        out[:] = np.frombuffer(self.template, np.uint8)
        rec = out.view(self.dtype)[:, 0]  # a view also of a column slice of a wider buffer
        rec["sec"] = stamps // 1_000_000_000
        rec["nanosec"] = stamps % 1_000_000_000
        for name, (_, count, kind) in self.fields.items():
            v = np.asarray(values[name])
            if kind == "f8":
                rec[name] = v.reshape(n, count)
            else:
                rec[name] = v.reshape(n).astype(bool)
        return out

    @cached_property
    def _constant_runs(self) -> list[tuple[int, int, np.dtype, np.ndarray]]:
        """The template's constant byte runs (start, end) with the widest unsigned integer
        type dividing their length and the template's values in it."""
        mask = self._constant_mask()
        edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
        out = []
        for a, b in zip(edges[0::2].tolist(), edges[1::2].tolist()):
            width = next(w for w in (8, 4, 2, 1) if (b - a) % w == 0)
            dt = np.dtype(f"<u{width}")
            out.append((a, b, dt, np.frombuffer(self.template[a:b], dt)))
        return out

    def empty(self, n: int) -> dict[str, np.ndarray]:
        """{field: (n, count) float or (n,) bool} arrays to fill with `values(..., out=)`."""
        return {name: np.empty((n, count)) if kind == "f8" else np.empty(n, bool)
                for name, (_, count, kind) in self.fields.items()}

    def values(self, data: np.ndarray, out: dict[str, np.ndarray] | None = None,
               at: int = 0) -> dict[str, np.ndarray]:
        """{field: (N, count) float or (N,) bool} of (N, size) uint8 rows (rows may be
        strided, e.g. payloads inside a buffer of whole records); raises LayoutMismatch if
        any template byte differs. With `out` (from `empty`), rows at..at+N of it are
        filled and `out` returned."""
        data = np.asarray(data, dtype=np.uint8).reshape(-1, self.size)
        if data.strides[1] != 1:
            data = np.ascontiguousarray(data)
        for a, b, dt, want in self._constant_runs:  # every template byte, a run at a time
            if np.any(data[:, a:b].view(dt) != want):
                raise LayoutMismatch(f"{self.msgtype}: messages do not have the fixed layout")
        rec = data.view(self.dtype)[:, 0]
        n = len(data)
        if out is None:
            out = self.empty(n)
        for name, (_, count, kind) in self.fields.items():
            dest = out[name][at:at + n]
            if kind == "f8":
                dest[:] = rec[name].reshape(n, count)
            else:
                np.not_equal(rec[name], 0, out=dest)
        return out

    def decode(self, data: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(stamps ns (N,), {field: (N, count) float or (N,) bool}) of (N, size) uint8 rows;
        raises LayoutMismatch if any template byte differs."""
        data = np.asarray(data, dtype=np.uint8).reshape(-1, self.size)
        out = self.values(data)
        rec = np.ascontiguousarray(data[:, 4:12]).view("<i4")
        stamps = rec[:, 0].astype(np.int64) * 1_000_000_000 + rec[:, 1].view("<u4")
        return stamps, out


class _Cdr:
    """A little-endian CDR (XCDR1, as rclpy/Fast DDS and rosbags write it) message builder
    that records where each named field lands; alignment is relative to the body, after
    the 4-byte encapsulation header."""

    def __init__(self) -> None:
        self.buf = bytearray(b"\x00\x01\x00\x00")
        self.fields: dict[str, tuple[int, int, str]] = {}

    def _align(self, n: int) -> None:
        self.buf += b"\0" * (-(len(self.buf) - 4) % n)

    def u32(self, v: int) -> None:
        self._align(4)
        self.buf += struct.pack("<I", v)

    def string(self, text: str) -> None:
        data = text.encode() + b"\0"
        self.u32(len(data))
        self.buf += data

    def header(self) -> None:
        self.buf += b"\0" * 8  # stamp: int32 sec, uint32 nanosec (at byte 4)
        self.string(c.FRAME_ID)

    def f64(self, name: str, count: int = 1) -> None:
        self._align(8)
        self.fields[name] = (len(self.buf), count, "f8")
        self.buf += b"\0" * (8 * count)

    def f64_seq(self, name: str | None, count: int) -> None:
        self.u32(count)
        if name is not None:
            self.f64(name, count)
        elif count:
            raise ValueError("an unnamed sequence must be empty")

    def boolean(self, name: str) -> None:
        self.fields[name] = (len(self.buf), 1, "b1")
        self.buf += b"\0"

    def layout(self, msgtype: str) -> Layout:
        self.buf += b"\0" * (-len(self.buf) % 4)  # the wire form (bagio.wire_form)
        return Layout(msgtype, bytes(self.buf), dict(self.fields))


def _stamped(msgtype: str, *fields: tuple[str, int]) -> Layout:
    """A message of a Header and float64 groups (Point, Vector3: 3; float64: 1)."""
    m = _Cdr()
    m.header()
    for name, count in fields:
        m.f64(name, count)
    return m.layout(msgtype)


@lru_cache(maxsize=1)
def layouts() -> dict[str, Layout]:
    """The fixed layouts of the per-tick contract topics, by topic name."""
    js = _Cdr()
    js.header()
    js.u32(len(c.AXES))
    for a in c.AXES:
        js.string(a)
    js.f64_seq("position", 3)
    js.f64_seq(None, 0)  # velocity
    js.f64_seq(None, 0)  # effort
    cmd = _Cdr()
    cmd.header()
    cmd.f64("effort")
    cmd.boolean("saturated")
    v3 = _stamped(c.DISTURBANCE.msgtype, ("vector", 3))
    out = {
        c.JOINT_STATES.name: js.layout(c.JOINT_STATES.msgtype),
        c.SETPOINT.name: _stamped(c.SETPOINT.msgtype, ("position", 3), ("velocity", 3),
                                  ("acceleration", 3), ("tangent", 3)),
        c.CONTOUR_ERROR.name: _stamped(c.CONTOUR_ERROR.msgtype, ("tracking_error", 3),
                                       ("contour_error", 3), ("magnitude", 1)),
        c.CC_CORRECTION.name: v3, c.DISTURBANCE.name: v3,
        c.TRUE_POSITION.name: _stamped(c.TRUE_POSITION.msgtype, ("point", 3)),
    }
    out.update({c.COMMANDS[a].name: cmd.layout(c.COMMANDS[a].msgtype) for a in c.AXES})
    return out


def layout(topic: str) -> Layout | None:
    """The fixed layout of a per-tick contract topic, None for others."""
    return layouts().get(topic)


def string_message(text: str) -> bytes:
    """A std_msgs/String in the wire form (what `bagio.Encoder.string` gives)."""
    m = _Cdr()
    m.string(text)
    return m.layout("std_msgs/msg/String").template


def fault_message(t_ns: int, axis: str, code: str, detail: str) -> bytes:
    """A mill_msgs/Fault stamped t_ns in the wire form (what `bagio.Encoder.fault` gives)."""
    m = _Cdr()
    m.buf += struct.pack("<iI", *c.split_stamp(t_ns))
    m.string(c.FRAME_ID)
    for s in (axis, code, detail):
        m.string(s)
    return m.layout(c.FAULT.msgtype).template


_STAMP = struct.Struct("<iI")


def stamp_of(data: bytes) -> int:
    """The header stamp (ns) of a serialized stamped message (little-endian CDR)."""
    if len(data) < 12 or data[:2] != b"\x00\x01":
        raise LayoutMismatch(f"{len(data)} bytes: not a stamped little-endian CDR message")
    sec, nsec = _STAMP.unpack_from(data, 4)
    return int(sec) * 1_000_000_000 + int(nsec)
