"""A live view of a run in Foxglove: serialized messages served over the Foxglove WebSocket
protocol (Foxglove's own SDK, `foxglove-sdk`), ROS-free.

Each topic is one channel: message encoding `cdr`, schema encoding `ros2msg`, schema name
the ROS type name (`mill_msgs/msg/ContourError`), schema data the type's full definition
text as a rosbag2 connection stores it (`msgdefs`). Messages go out as the CDR bytes they
are, with their log time (ns). The Foxglove app connects to `ws://HOST:PORT` ("Open
connection", Foxglove WebSocket); the layout `share/mill_live/layouts/mill_live.json`
plots the errors and commands and shows the planned path in 3D.

The tee from a recorder, which holds exactly these three things per topic (a
`BagRecorder`: `add_topic` computes the definition text `full`, `write` gets the bytes):

    live = LiveServer(port=8765)                  # serving now, on 127.0.0.1 only
    live.channel(topic, msgtype, msgdef)          # once per topic (BagRecorder.add_topic)
    live.publish(topic, log_time_ns, cdr)         # per message (BagRecorder.write)
    live.close()                                  # after the bag closed

so `BagRecorder` gets `live: LiveServer | None = None` and, behind `if live is not None`,
one call in `add_topic` and one in `write` (the graph's recorder node and the manager's
`loop_recorder` write message by message): with live off a message costs that one test
(0.06 us measured). With live on and no client connected, `publish` is a dict look-up and
the SDK's log call (about 1 us); a client gets the messages of the channels it subscribed
to, from then on. `write_ticks` (the offline writer's bulk path) would publish row by row,
`publish(topic, stamps_ns[k], rows[k].tobytes())`; an offline run outpaces any viewer,
whose oldest messages then drop (`backlog`).

Beyond the tee:
- Latched channels (by default the contract topics that are not per tick: the scenario,
  faults, e-stop, readiness, diagnostics) keep their newest message and send it again when
  a client subscribes, so a viewer that connects mid-run still sees the scenario and the
  last fault (the clients already subscribed get it once more).
- The planned path: the scenario message (`/mill/scenario`) is planned in a worker thread
  (`planned.planned_path_cdr`: the setpoints ahead, at most 4000 poses) and published as a
  `nav_msgs/msg/Path` on `/mill/live/planned_path` (latched), for the 3D panel. A scenario
  that cannot be planned sends a warning status to the clients instead.
- The run's clock: the server announces the newest log time (the `time` capability) every
  20 ms of log time and whenever it goes back, so the app's clock is the run's (sim time in
  lockstep) and the plots' time windows follow it.

Thread safety: `publish` and `channel` may be called from any one thread (a recorder's);
the SDK sends from its own threads.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass

import foxglove
from foxglove import Schema
from foxglove.websocket import Capability, ChannelView, Client, ServerListener, StatusLevel

from mill_common import contract as c
from mill_live.msgdefs import definition
from mill_live.planned import PATH_TYPE, PLANNED_PATH, planned_path_cdr, string_of_cdr

__all__ = ["LiveServer", "LiveServerError", "DEFAULT_HOST", "DEFAULT_PORT", "LATCHED",
           "TIME_STEP_NS", "BACKLOG", "check_address"]

DEFAULT_HOST = "127.0.0.1"  # local only; another address serves the network
DEFAULT_PORT = 8765  # Foxglove's default WebSocket port
TIME_STEP_NS = 20_000_000  # the clock is announced every 20 ms of log time
# messages queued per client before the oldest is dropped: a second of a 1 kHz run's ten
# per-tick topics (the SDK's default, 1024, is a tenth of that)
BACKLOG = 10_000
LATCHED = frozenset(t.name for t in c.CONTRACT_TOPICS.values() if not t.per_tick)


class LiveServerError(OSError):
    """The server cannot listen (address in use, unknown host): one line for the user."""


def check_address(host: str, port: int) -> None:
    """ValueError unless `host` is a non-empty name or address and 0 <= `port` <= 65535
    (0: a free port, see `LiveServer.port`)."""
    if not isinstance(host, str) or not host.strip() or any(ch.isspace() for ch in host):
        raise ValueError(f"live host: expected a host name or address, got {host!r}")
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"live port: expected 0..65535 (0: any free port), got {port!r}")


@dataclass
class _Channel:
    channel: foxglove.Channel
    msgtype: str
    msgdef: str
    latched: bool
    scenario: bool  # its messages are scenario texts: planned into the path
    last: tuple[int, bytes] | None = None  # newest (log time, bytes) of a latched channel
    subscribers: int = 0


class _Listener(ServerListener):
    """The SDK's server listener: counts subscriptions, resends latched messages."""

    def __init__(self, server: LiveServer) -> None:
        self.server = server
        self.by_id: dict[int, _Channel] = {}

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        ch = self.by_id.get(channel.id)
        if ch is None:
            return
        ch.subscribers += 1
        if ch.latched:  # after this callback returns: the subscription is in place then
            self.server._jobs.put(lambda: self.server._resend(ch))

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        ch = self.by_id.get(channel.id)
        if ch is not None:
            ch.subscribers = max(0, ch.subscribers - 1)


class LiveServer:
    """A Foxglove WebSocket server of CDR channels, listening from construction to `close`.

    `host`/`port`: where to listen (127.0.0.1: this machine only; port 0: a free one, read
    it from `port`); `name`: the server's name in the app; `planned_path`: publish the
    planned path of each scenario message; `backlog`: messages queued per client (a client
    that falls further behind loses the oldest). Raises ValueError for a bad address and
    LiveServerError if it cannot listen.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 name: str = "mill-motion", planned_path: bool = True,
                 backlog: int = BACKLOG) -> None:
        check_address(host, port)
        self.host = host
        self.plan_error = ""  # why the newest scenario gave no planned path ("" = it did)
        self.planned_paths = 0  # planned paths published
        self._context = foxglove.Context()
        self._channels: dict[str, _Channel] = {}
        self._lock = threading.Lock()
        self._plan = planned_path
        self._time_next = 0  # announce the clock at a log time >= this ...
        self._time_back = 0  # ... or below the last one announced
        self._listener = _Listener(self)
        self._jobs: queue.Queue[Callable[[], None] | None] = queue.Queue()
        try:
            self._server = foxglove.start_server(
                name=name, host=host, port=port, capabilities=[Capability.Time],
                server_listener=self._listener, context=self._context,
                message_backlog_size=backlog)
        except RuntimeError as exc:
            reason = str(exc).split("Failed to bind port: ", 1)[-1]
            raise LiveServerError(f"cannot serve the live view on {host}:{port}: "
                                  f"{reason}") from None
        self._closed = False
        self._worker = threading.Thread(target=self._work, name="live-worker", daemon=True)
        self._worker.start()

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return self._server.port

    @property
    def url(self) -> str:
        """`ws://HOST:PORT`, what the Foxglove app opens."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def channel(self, topic: str, msgtype: str, msgdef: str, *,
                latched: bool | None = None) -> None:
        """Declare `topic` of ROS type `msgtype` ('pkg/msg/Type') with its full ros2msg
        definition text `msgdef`; clients see it at once. `latched`: keep the newest message
        for late subscribers (None: the contract topics that are not per tick). Declaring a
        topic again with the same type and text does nothing; otherwise ValueError."""
        with self._lock:
            old = self._channels.get(topic)
            if old is not None:
                if (old.msgtype, old.msgdef) != (msgtype, msgdef):
                    raise ValueError(f"live topic {topic}: declared as {old.msgtype}, now "
                                     f"{msgtype} (or with another definition)")
                return
            if self._closed:
                raise RuntimeError("the live server is closed")
            schema = Schema(name=msgtype, encoding="ros2msg", data=msgdef.encode())
            ch = foxglove.Channel(topic, schema=schema, message_encoding="cdr",
                                  context=self._context)
            rec = _Channel(ch, msgtype, msgdef, topic in LATCHED if latched is None else latched,
                           self._plan and topic == c.SCENARIO.name)
            self._listener.by_id[ch.id()] = rec
            self._channels[topic] = rec

    def publish(self, topic: str, log_time_ns: int, cdr: bytes | memoryview) -> None:
        """Send one serialized message of a declared topic (KeyError otherwise) with log
        time `log_time_ns` (ns; a recorder's: the header stamp) to its subscribers."""
        rec = self._channels[topic]
        data = cdr if type(cdr) is bytes else bytes(cdr)
        rec.channel.log(data, log_time=log_time_ns)
        if log_time_ns >= self._time_next or log_time_ns < self._time_back:
            self._server.broadcast_time(log_time_ns)
            self._time_back, self._time_next = log_time_ns, log_time_ns + TIME_STEP_NS
        if rec.latched:
            rec.last = (log_time_ns, data)
            if rec.scenario:
                self._jobs.put(lambda: self._publish_plan(log_time_ns, data))

    def subscribers(self, topic: str) -> int:
        """How many client subscriptions `topic` has now (0 for an undeclared topic)."""
        rec = self._channels.get(topic)
        return rec.subscribers if rec is not None else 0

    @property
    def topics(self) -> dict[str, str]:
        """The declared topics: topic -> ROS type name."""
        return {t: r.msgtype for t, r in self._channels.items()}

    def close(self) -> None:
        """Stop the worker (after its pending jobs) and the server. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._jobs.put(None)
        self._worker.join(timeout=10.0)
        for rec in self._channels.values():
            rec.channel.close()
        self._server.stop()

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the worker thread ----------------------------------------------------------------

    def _work(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            job()

    def _resend(self, rec: _Channel) -> None:
        last = rec.last
        if last is not None:
            rec.channel.log(last[1], log_time=last[0])

    def _publish_plan(self, log_time_ns: int, data: bytes) -> None:
        try:
            _, path = planned_path_cdr(string_of_cdr(data))
        except (ValueError, KeyError) as exc:  # ConfigError too: a scenario not planned here
            self.plan_error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            self._server.publish_status(f"no planned path: {self.plan_error}",
                                        StatusLevel.Warning, id="planned_path")
            return
        self.plan_error = ""
        self._server.remove_status(["planned_path"])
        if self._closed:
            return
        self.channel(PLANNED_PATH, PATH_TYPE, definition(PATH_TYPE), latched=True)
        rec = self._channels[PLANNED_PATH]
        rec.last = (log_time_ns, path)  # not through publish: the clock stays the run's
        rec.channel.log(path, log_time=log_time_ns)
        self.planned_paths += 1
