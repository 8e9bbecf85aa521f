"""The `udp` backend against the DAQ emulator process (real sockets, real processes)."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix

from mill_plant import daq_protocol as p
from mill_plant.backends import BackendError, SimBackend, make_backend
from mill_plant.daq_emulator import machine_sim, parse_address
from mill_plant.udp_backend import UdpBackend, query_status

DIST = "[{type: noise, rms_um: 0.05, bandwidth_hz: 100}, {type: sinusoid, axes: [x, z], " \
       "amplitude_um: 2.0, frequency_hz: 3.0}]"
EMULATOR = str(Path(get_package_prefix("mill_plant")) / "lib" /
               "mill_plant" / "daq_emulator")


def start_emulator(*extra: str, hb_timeout_s: float | None = None
                   ) -> tuple[subprocess.Popen, str]:
    """The emulator on a free port (heartbeat timeout: its default unless given)."""
    hb = ["--heartbeat-timeout-s", str(hb_timeout_s)] if hb_timeout_s is not None else []
    proc = subprocess.Popen(
        [EMULATOR, "--bind", "127.0.0.1:0", "--seed", "7", "--disturbance", DIST, *hb, *extra],
        stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    line = proc.stderr.readline()  # "daq_emulator: listening on 127.0.0.1:PORT"
    assert "listening on" in line, line + proc.stderr.read()
    return proc, line.split()[-1]


@pytest.fixture
def emulator():
    procs = []

    def make(*extra: str, **kw):
        proc, addr = start_emulator(*extra, **kw)
        procs.append(proc)
        return proc, addr

    yield make
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        proc.wait(10)


def law(k: int, y) -> tuple[float, float, float]:
    """A command sequence that depends on the readings (so any difference shows)."""
    return (3.0 * math.sin(0.05 * k) - 1e5 * y[0], 2.0 * math.cos(0.03 * k) - 1e5 * y[1],
            1.0 - 2e5 * y[2])


def run(b, n: int) -> list[tuple]:
    out = []
    b.open()
    b.enable_amplifiers()
    b.release_brake()
    for k in range(n):
        y = b.read_encoders(k)
        out.append((y, b.ground_truth(k)))
        b.write_commands(k, law(k, y))
    return out


def reference(n: int) -> list[tuple]:
    sim = machine_sim("machine_default", 1000.0, DIST, 7)
    return run(SimBackend(sim), n)


def test_emulator_run_equals_the_in_process_simulator_bit_for_bit(emulator):
    _, addr = emulator()
    b = make_backend("udp", address=addr, timeout_s=1.0)  # equality, not timing: a loaded
    got = run(b, 300)  # machine may starve the emulator longer than the default 3 x 0.2 s
    assert b.amplifiers_enabled and not b.brake_engaged
    b.close()
    assert got == reference(300)
    assert not b.amplifiers_enabled and b.brake_engaged


def test_the_emulator_runs_past_any_table_length_and_across_sessions(emulator):
    """No run length: tick 70 000 (beyond two whole-run chunks of the disturbance) reads the
    disturbance of that tick, as a plant of any length evaluates it. A second session counts
    its ticks from 0 again while the machine's time and state go on: its tick 0 is the
    machine's tick after the first session's last."""
    _, addr = emulator(hb_timeout_s=30.0)
    from mill_plant.disturbance import DisturbanceTable, parse_disturbance_text

    table = DisturbanceTable(parse_disturbance_text(DIST), 1000.0, 80_000, 7)
    b = UdpBackend(addr, timeout_s=20.0, heartbeat_timeout_s=30.0)  # 70 000 ticks to step
    b.open()
    b.enable_amplifiers()
    b.release_brake()
    b.read_encoders(0)
    b.write_commands(0, (0.5, 0.0, -0.5))
    far = 70_000
    b.read_encoders(far)  # the DAQ holds the last command and steps its plant up to the tick
    true, dist = b.ground_truth(far)
    assert dist == table.at(far) and dist[0] != 0.0 and dist[2] != 0.0
    assert true[0] != 0.0  # the held command moved the axis
    b.write_commands(far, (0.0, 0.0, 0.0))
    b.close()
    second = UdpBackend(addr, timeout_s=5.0)
    second.open()
    assert second.read_encoders(0) is not None
    true2, dist2 = second.ground_truth(0)
    assert dist2 == table.at(far + 1)  # the machine's tick far + 1
    assert true2[0] != 0.0  # where the first session left the axis (braked since)
    second.close()


def test_the_emulator_refuses_a_cutting_load_in_one_line():
    res = subprocess.run([EMULATOR, "--bind", "127.0.0.1:0", "--disturbance",
                          "[{type: cutting}]"], capture_output=True, text=True)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [res.stderr.strip()]
    assert "daq_emulator: error: " in res.stderr and "cutting load" in res.stderr


def test_repeated_requests_are_answered_from_the_cache_not_executed_twice(emulator):
    _, addr = emulator("--loss-rate", "0.1")  # the emulator drops a tenth of its replies
    # short tries, so the losses are retried; many, so a starved emulator (a loaded machine:
    # 8 x 0.02 s were seen to run out) is waited for
    b = UdpBackend(addr, timeout_s=0.02, attempts=50, loss_rate=0.1, loss_seed=3)
    got = run(b, 150)
    assert b.retries > 10 and b.failure is None
    b.close()
    assert got == reference(150)


def test_killed_emulator_faults_the_next_exchange_quickly(emulator):
    proc, addr = emulator()
    b = UdpBackend(addr, timeout_s=0.05, attempts=3)
    run(b, 10)
    proc.kill()
    proc.wait()
    t0 = time.monotonic()
    with pytest.raises(BackendError, match="DAQ link lost"):
        for k in range(10, 1000):
            b.write_commands(k, (0.0, 0.0, 0.0))
            b.read_encoders(k + 1)
    assert time.monotonic() - t0 < 3 * 0.05 + 0.5
    assert not b.amplifiers_enabled and b.brake_engaged
    with pytest.raises(BackendError):  # latched: every later call raises too
        b.read_encoders(1000)
    b.disable_amplifiers()  # never raises on a dead link
    b.engage_brake()
    b.close()


def test_packet_loss_beyond_the_retries_faults(emulator):
    _, addr = emulator()
    b = UdpBackend(addr, timeout_s=0.02, attempts=2, loss_rate=0.6, loss_seed=1)
    with pytest.raises(BackendError, match=r"no reply to \w+ of tick \d+ .*2 x 0.02 s"):
        run(b, 1000)
    assert b.failure is not None and not b.amplifiers_enabled
    b.close()


def test_a_late_reply_is_waited_for_at_bring_up_but_is_a_lost_link_per_tick(emulator):
    """The emulator stopped for 0.15 s (a reply as late as a busy machine may make it) with a
    per-tick timeout of 2 x 0.02 s: open, ENABLE and RELEASE wait for it (the bring-up
    handshake's own timeout), a READ does not (the per-tick timeout detects the loss)."""
    proc, addr = emulator(hb_timeout_s=5.0)
    b = UdpBackend(addr, timeout_s=0.02, attempts=2, heartbeat_timeout_s=2.0)

    def late(call):
        proc.send_signal(signal.SIGSTOP)
        resume = threading.Timer(0.15, proc.send_signal, (signal.SIGCONT,))
        resume.start()
        try:
            return call()
        finally:
            resume.join()

    late(b.open)
    late(b.enable_amplifiers)
    late(b.release_brake)
    assert b.amplifiers_enabled and not b.brake_engaged and b.failure is None
    with pytest.raises(BackendError, match=r"no reply to READ of tick 0 .*2 x 0.02 s"):
        late(lambda: b.read_encoders(0))
    b.close()


DRIVER = """
import sys, time
from mill_plant.udp_backend import UdpBackend
b = UdpBackend(sys.argv[1])
b.open(); b.enable_amplifiers(); b.release_brake(); b.read_encoders(0)
print("active", flush=True)
time.sleep(60)
"""


def test_emulator_disables_its_amplifiers_when_the_driver_heartbeat_stops(emulator):
    """The defaults of both ends (heartbeat 20 ms, timeout 1 s: daq_protocol)."""
    emu, addr = emulator()
    driver = subprocess.Popen([sys.executable, "-c", DRIVER, addr], stdout=subprocess.PIPE,
                              text=True)
    assert driver.stdout is not None and driver.stdout.readline().strip() == "active"
    time.sleep(1.2)  # longer than the heartbeat timeout: the heartbeat keeps it enabled
    state, age = query_status(addr)
    assert state.amplifiers_enabled and not state.brake_engaged and 0 <= age < 1.0
    driver.kill()
    driver.wait()
    t0 = time.monotonic()
    while query_status(addr)[0].amplifiers_enabled and time.monotonic() - t0 < 2.0:
        time.sleep(0.01)
    elapsed = time.monotonic() - t0
    state, age = query_status(addr)
    assert not state.amplifiers_enabled and state.brake_engaged and age == -1.0
    assert 0.5 < elapsed < 1.0 + 0.5  # the heartbeat timeout plus scheduling slack
    assert emu.poll() is None


def test_protocol_round_trip_and_refusals():
    m = p.Message(p.Kind.WRITE, 0xFFFFFFFF, -3, p.REPLY, p.pack_floats((1.0, -2.5, 3e-9)))
    assert p.decode(p.encode(m)) == m
    assert p.unpack_floats(p.decode(p.encode(m)).payload, 3) == (1.0, -2.5, 3e-9)
    with pytest.raises(p.ProtocolError):
        p.decode(b"MDAQ")
    with pytest.raises(p.ProtocolError):
        p.decode(b"XXXX" + bytes(16))
    assert parse_address("[::1]:9") == ("::1", 9)
    assert parse_address("198.18.0.1") == ("198.18.0.1", 47800)
    with pytest.raises(ValueError, match="bad UDP address"):
        parse_address("host:port")
    with pytest.raises(ValueError, match="heartbeat timeout > period"):
        UdpBackend("127.0.0.1:1", heartbeat_period_s=0.5, heartbeat_timeout_s=0.1)


def test_emulator_refuses_bad_arguments_in_one_line():
    res = subprocess.run([EMULATOR, "--bind", "127.0.0.1:0", "--model", "nope"],
                         capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [res.stderr.strip()]
    assert res.stderr.startswith("daq_emulator: error: unknown machine model 'nope'")


def test_the_drivers_handshake_timeout_parameter_waits_for_a_late_daq(emulator, ros_context):
    """axis_driver's `udp_handshake_timeout_s` reaches the backend: the DAQ stopped for
    0.3 s during configure, per-tick timeout 1 x 0.02 s: a 2 s handshake waits for its OPEN
    reply, a 0.05 s one fails the transition (safe, nothing configured)."""
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    from mill_plant.axis_driver_node import AxisDriverNode

    proc, addr = emulator(hb_timeout_s=5.0)
    for wait_s, ok in ((2.0, True), (0.05, False)):  # the failed one last: it leaves a session
        node = AxisDriverNode("axis_driver", context=ros_context, parameter_overrides=[
            Parameter(k, value=v) for k, v in {
                "backend": "udp", "address": addr, "udp_timeout_s": 0.02, "udp_attempts": 1,
                "udp_handshake_timeout_s": wait_s, "heartbeat_timeout_s": 5.0,
                "n_ticks": 10}.items()])
        try:
            proc.send_signal(signal.SIGSTOP)
            resume = threading.Timer(0.3, proc.send_signal, (signal.SIGCONT,))
            resume.start()
            try:
                result = node.trigger_configure()
            finally:
                resume.join()
            assert (result == TransitionCallbackReturn.SUCCESS) is ok, node._why
            if ok:
                assert node.io is not None and node.io.backend.failure is None
                node.trigger_cleanup()
            else:
                assert node.io is None
                assert "no reply to OPEN of tick 0" in node._why and "1 x 0.05 s" in node._why
        finally:
            node.destroy_node()


def test_a_failed_activation_says_why_and_leaves_the_driver_safe(emulator, ros_context):
    """The DAQ stops answering between configure and activate (0.05 s handshake): activate
    fails with the backend's reason logged and kept (with `autostart` the node then exits
    2 with it), and the driver is back to unconfigured, its backend closed."""
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    from mill_plant.axis_driver_node import AxisDriverNode

    proc, addr = emulator(hb_timeout_s=5.0)
    node = AxisDriverNode("axis_driver", context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {
            "backend": "udp", "address": addr, "udp_timeout_s": 0.02, "udp_attempts": 1,
            "udp_handshake_timeout_s": 0.05, "heartbeat_timeout_s": 5.0, "n_ticks": 10}.items()])
    try:
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        backend = node.io.backend
        proc.send_signal(signal.SIGSTOP)
        try:
            assert node.trigger_activate() == TransitionCallbackReturn.ERROR
        finally:
            proc.send_signal(signal.SIGCONT)
        assert node._why.startswith("backend 'udp' did not activate: DAQ link lost: no reply "
                                    "to ENABLE of tick 0"), node._why
        assert node.io is None and not backend.amplifiers_enabled and backend.brake_engaged
    finally:
        node.destroy_node()
