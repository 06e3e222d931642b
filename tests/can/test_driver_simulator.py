"""Driver and simulated H3 back to back on python-can's in-process ``virtual`` interface.

A third bus on the same channel (``can.Notifier`` + a listener) records the wire, so the
assertions are about frames as the exoskeleton would receive them, not about driver state.
Time is real: bounds are loose enough for a loaded 2-core CI machine, never so loose that
the behaviour under test could be absent and still pass.
"""

from __future__ import annotations

import itertools
import struct
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import can
import numpy as np
import pytest

from appliance.can import h3_driver as d
from appliance.can import h3_protocol as p
from appliance.can.config import CanConfig
from appliance.can.h3_simulator import H3Simulator, apply_control_message, simulator_from_config
from appliance.motion.config import load_motion_config

_channels = itertools.count()
MOTION = load_motion_config()


class WireRecorder(can.Listener):
    """Everything on the channel, as (send time.time() stamped by the virtual bus, id,
    payload)."""

    def __init__(self) -> None:
        self.frames: list[tuple[float, int, bytes]] = []
        self._lock = threading.Lock()

    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            self.frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))

    def host_frames(self, since: float = 0.0) -> list[tuple[float, int, bytes]]:
        with self._lock:
            return [f for f in self.frames if f[1] in p.HOST_COMMAND_IDS and f[0] >= since]

    def count(self, arb: int, since: float = 0.0) -> int:
        with self._lock:
            return sum(1 for f in self.frames if f[1] == arb and f[0] >= since)


@dataclass
class Rig:
    channel: str
    sim: H3Simulator
    driver: d.H3Driver
    wire: WireRecorder
    buses: list[can.BusABC] = field(default_factory=list)

    def cycles(self, n: int) -> list[d.Cycle]:
        return [self.driver.wait_cycle() for _ in range(n)]

    def run_until(self, predicate, timeout_s: float = 2.0) -> list[d.Cycle]:  # type: ignore[no-untyped-def]
        out: list[d.Cycle] = []
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            c = self.driver.wait_cycle()
            out.append(c)
            if predicate(c):
                return out
        raise AssertionError(f"condition not reached in {timeout_s} s; last {out[-1:]}")


def driver_config(**overrides: float) -> d.H3DriverConfig:
    return d.H3DriverConfig.from_configs(CanConfig(), MOTION.limits.min_angle_deg,
                                         MOTION.limits.max_angle_deg, **overrides)


def make_rig(posture: str = "sit", start_sim: bool = True, **overrides: float) -> Rig:
    channel = f"h3test{next(_channels)}"
    sim_bus = can.Bus(interface="virtual", channel=channel)
    host_bus = can.Bus(interface="virtual", channel=channel)
    sniff_bus = can.Bus(interface="virtual", channel=channel)
    wire = WireRecorder()
    notifier = can.Notifier(sniff_bus, [wire], timeout=0.05)
    sim = simulator_from_config(sim_bus, posture)
    if start_sim:
        sim.start()
    cfg = {"feedback_timeout_s": 0.25, **overrides}  # robust default; loss tests use 0.03
    driver = d.H3Driver(host_bus, driver_config(**cfg), bus_factory=lambda: can.Bus(
        interface="virtual", channel=channel))
    rig = Rig(channel, sim, driver, wire, [sim_bus, sniff_bus])
    rig.notifier = notifier  # type: ignore[attr-defined]
    return rig


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = make_rig()
    yield r
    close(r)


def close(r: Rig) -> None:
    r.sim.stop()
    r.notifier.stop()  # type: ignore[attr-defined]
    r.driver.close()
    for b in r.buses:
        b.shutdown()


def wait_for(predicate, timeout_s: float = 1.0) -> bool:  # type: ignore[no-untyped-def]
    """Poll until ``predicate()``: the recorder runs on the notifier's thread."""
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            return False
        time.sleep(0.005)
    return True


def sent_setpoints(r: Rig, since: float = 0.0) -> list[tuple[int, ...]]:
    return [struct.unpack("<6b", f[2]) for f in r.wire.host_frames(since) if f[1] == 72]


# --- start-up ---------------------------------------------------------------------------

def test_startup_sequence_order_on_the_wire(rig: Rig) -> None:
    fb = rig.driver.start()
    time.sleep(0.05)
    host = rig.wire.host_frames()
    ids = [f[1] for f in host]
    # hold first, then high-resolution mode and the accepted angles, then position control
    assert ids[:4] == [71, 85, 75, 80]
    assert host[0][2] == bytes([5] * 6)
    assert host[1][2] == bytes([3, 0, 0, 0, 0, 0])
    assert struct.unpack("<6b", host[2][2]) == (-25, 0, -25, -25, 0, -25)
    assert struct.unpack("<6b", host[3][2]) == (100, 100, 25, 100, 100, 25)
    first_72 = ids.index(72)
    enable = next(i for i, f in enumerate(host) if f[1] == 71 and f[2] == bytes([1] * 6))
    assert first_72 < enable, "the measured-angle setpoint must precede control type 1"
    # the posture was read from complete bursts before position control was enabled
    t_enable = host[enable][0]
    assert rig.wire.count(59) >= 3
    assert sum(1 for f in rig.wire.frames if f[1] == 59 and f[0] < t_enable) >= 3
    # first setpoint == measured posture (sitting), rounded: no jump
    np.testing.assert_allclose(struct.unpack("<6b", host[first_72][2]),
                               np.round(fb.angles_deg), atol=0.5)
    assert rig.sim.stats.max_enable_offset_deg <= 0.5
    assert rig.driver.mode is d.DriveMode.POSITION
    assert rig.sim.control_types == [p.ControlType.POSITION] * 6


def test_startup_without_an_exoskeleton_times_out_holding() -> None:
    r = make_rig(start_sim=False, startup_timeout_s=0.3)
    try:
        t0 = time.time()
        with pytest.raises(d.StartupError, match="no posture"):
            r.driver.start()
        assert 0.25 < time.time() - t0 < 1.5
        time.sleep(0.05)
        host = r.wire.host_frames()
        assert host[0][1] == 71 and host[0][2] == bytes([5] * 6)
        assert {f[1] for f in host} <= {71, 75, 80, 85}, "no setpoint without a posture"
        assert all(f[2] == bytes([5] * 6) for f in host if f[1] == 71)
        assert r.wire.count(85) >= 2, "communication mode re-sent while waiting"
    finally:
        close(r)


def test_startup_refuses_position_control_outside_accepted_angles() -> None:
    r = make_rig(posture="stand")
    try:
        with r.sim._lock:  # the wearer's knee hyper-extended 4 degrees (beyond min 0)
            r.sim.plant.angle_deg = np.array([0.0, -4.0, 0.0, 0.0, 0.0, 0.0])
            r.sim._hold_target = r.sim.plant.angle_deg.copy()
        with pytest.raises(d.StartupError, match="refused"):
            r.driver.start()
        time.sleep(0.05)
        assert sent_setpoints(r) == []
        assert r.sim.control_types == [p.ControlType.STOPPED] * 6
    finally:
        close(r)


def test_enable_refuses_a_start_far_from_the_measured_angles(rig: Rig) -> None:
    fb = rig.driver.start(enable_position=False)
    assert rig.driver.mode is d.DriveMode.HOLD
    assert not rig.driver.enable_position_control(np.asarray(fb.angles_deg) - 10.0)
    rig.cycles(2)
    assert rig.driver.enable_position_control()
    assert rig.driver.mode is d.DriveMode.POSITION


# --- normal running -----------------------------------------------------------------------

def test_motion_controller_stand_up_keeps_every_frame_inside_accepted_angles(rig: Rig) -> None:
    from appliance.motion.controller import MotionController

    fb = rig.driver.start()
    ctl = MotionController(MOTION, fb.angles_deg)
    assert ctl.state == "sit"
    assert ctl.handle_intent("stand").accepted
    t_start = time.time()
    burst_cycles = 0
    for _ in range(350):
        c = rig.driver.wait_cycle()
        burst_cycles += c.clocked_by_burst
        fb2 = c.latest_feedback
        assert fb2 is not None
        tick = ctl.step(fb2.angles_deg, fb2.velocities_deg_s)
        if tick.hold:
            rig.driver.hold()
        else:
            assert rig.driver.send_setpoints(tick.q_cmd_deg)
        if ctl.state == "stand":
            break
    assert ctl.state == "stand", ctl.fault_reason
    assert burst_cycles > 150, "the cycle must be clocked by the status burst"
    time.sleep(0.05)
    sps = np.array(sent_setpoints(rig, t_start))
    assert len(sps) > 150
    lo, hi = np.array((-25, 0, -25, -25, 0, -25)), np.array((100, 100, 25, 100, 100, 25))
    assert np.all(sps >= lo) and np.all(sps <= hi)
    assert np.max(np.abs(np.diff(sps, axis=0))) <= 3  # limiter: 2 deg/tick + rounding
    assert rig.sim.stats.setpoints_outside_accepted == 0
    assert np.max(np.abs(rig.sim.angle_deg)) < MOTION.posture_tolerance_deg + 1


def test_setpoint_outside_limits_is_refused_and_holds(rig: Rig) -> None:
    fb = rig.driver.start()
    bad = np.array(fb.angles_deg, dtype=float)
    bad[1] = 101.0  # knee above max 100: a limiter bug upstream
    t0 = time.time()
    assert rig.driver.send_setpoints(bad) is False
    assert rig.driver.mode is d.DriveMode.HOLD
    assert rig.driver.send_setpoints(fb.angles_deg) is False, "hold is latched"
    c = rig.driver.wait_cycle()
    assert any(isinstance(e, d.SetpointRefused) for e in c.events)
    time.sleep(0.05)
    assert sent_setpoints(rig, t0) == []
    assert any(f[1] == 71 and f[2] == bytes([5] * 6) for f in rig.wire.host_frames(t0))
    for nonfinite in (np.nan, np.inf):
        q = np.array(fb.angles_deg, dtype=float)
        q[0] = nonfinite
        assert rig.driver.quantize(q) == f"non-finite setpoint {q.tolist()}"


def test_quantize_rounds_inside_limits_that_are_not_whole_degrees() -> None:
    lo = np.array([-24.6, 0.3, -25, -25, 0, -25])
    hi = np.array([99.6, 100, 25, 100, 100, 24.5])
    cfg = d.H3DriverConfig.from_configs(CanConfig(), lo, hi)
    assert cfg.min_accepted_angle_deg[:2] == (-24, 1)
    assert cfg.max_accepted_angle_deg[0] == 99 and cfg.max_accepted_angle_deg[5] == 24
    bus = can.Bus(interface="virtual", channel="quantize")
    try:
        drv = d.H3Driver(bus, cfg)
        assert drv.quantize([99.6, 0.3, 0, -24.6, 50, 24.5]) == [99, 1, 0, -25, 50, 24]
        assert drv.quantize([-24.6, 0.5, 0, 0, 0, 0]) == [-24, 1, 0, 0, 0, 0]
        assert isinstance(drv.quantize([99.7, 50, 0, 0, 50, 0]), str)
    finally:
        bus.shutdown()


# --- faults -------------------------------------------------------------------------------

def test_feedback_loss_holds_then_recovery_does_not_reenable() -> None:
    r = make_rig(feedback_timeout_s=0.03)
    try:
        fb = r.driver.start()
        r.cycles(3)
        r.sim.drop_feedback()
        t_drop = time.time()
        cycles = r.run_until(lambda c: any(isinstance(e, d.FeedbackLost) for e in c.events),
                             timeout_s=1.0)
        t_lost = time.time()
        assert t_lost - t_drop < 0.2
        assert r.driver.mode is d.DriveMode.HOLD and not cycles[-1].feedback_ok
        # the local timer keeps the cycle going without bursts, on the 10 ms grid
        timer = r.cycles(10)
        assert not any(c.clocked_by_burst for c in timer)
        spacing = np.diff([c.t_s for c in timer])
        assert 0.005 < float(np.median(spacing)) < 0.03
        assert r.driver.send_setpoints(fb.angles_deg) is False
        # keep cycling for over three resend periods (0.1 s) after the loss: the link setup
        # is re-sent at least twice more; the recorder's thread may deliver a little late
        r.run_until(lambda c: time.time() - t_lost > 0.35, timeout_s=2.0)
        assert wait_for(lambda: r.wire.count(85, t_lost) >= 2), \
            "communication mode re-sent to recover"
        assert any(f[1] == 71 and f[2] == bytes([5] * 6) for f in r.wire.host_frames(t_drop))
        assert sent_setpoints(r, t_lost) == []
        assert r.sim.control_types == [p.ControlType.STOPPED] * 6
        r.sim.restore_feedback()
        r.run_until(lambda c: any(isinstance(e, d.FeedbackRestored) for e in c.events))
        r.cycles(5)
        assert r.driver.mode is d.DriveMode.HOLD, "recovery never re-enables motion"
        assert r.sim.control_types == [p.ControlType.STOPPED] * 6
        assert r.driver.enable_position_control(), "an explicit re-enable works again"
    finally:
        close(r)


def test_joint_failure_state_is_reported_and_holds(rig: Rig) -> None:
    rig.driver.start()
    rig.cycles(3)
    t0 = time.time()
    rig.sim.fail_joint(4)
    cycles = rig.run_until(lambda c: any(isinstance(e, d.JointFailure) for e in c.events))
    ev = next(e for e in cycles[-1].events if isinstance(e, d.JointFailure))
    assert ev == d.JointFailure("lk", 25)
    assert rig.driver.mode is d.DriveMode.HOLD
    time.sleep(0.05)
    assert any(f[1] == 71 and f[2] == bytes([5] * 6) for f in rig.wire.host_frames(t0))
    assert not rig.driver.enable_position_control(), "no position control while failed"


def test_battery_low_is_reported_once(rig: Rig) -> None:
    rig.driver.start()
    rig.sim.set_battery(16.0)
    cycles = rig.run_until(lambda c: any(isinstance(e, d.BatteryLow) for e in c.events))
    assert next(e for e in cycles[-1].events if isinstance(e, d.BatteryLow)).battery_v == 16.0
    later = rig.cycles(10)
    assert not any(isinstance(e, d.BatteryLow) for c in later for e in c.events)


def test_malformed_frames_are_counted_and_never_become_feedback(rig: Rig) -> None:
    rig.driver.start()
    rig.cycles(2)
    bursts_before = rig.driver.stats.bursts
    for kind in ("wrong_dlc", "angle_out_of_range", "velocity_out_of_range", "duplicate",
                 "missing", "bad_status", "garbage"):
        rig.sim.send_malformed(kind, 3)
    n_bad = 21
    rig.run_until(lambda c: sum(rig.sim.stats.malformed_sent.values()) >= n_bad)
    rig.cycles(5)
    counts = rig.driver.stats.rejections.counts
    for kind in (p.RejectKind.WRONG_DLC, p.RejectKind.ANGLE_OUT_OF_RANGE,
                 p.RejectKind.VELOCITY_OUT_OF_RANGE, p.RejectKind.BURST_INCOMPLETE,
                 p.RejectKind.RUN_TIME_OUT_OF_RANGE, p.RejectKind.BURST_TAINTED):
        assert counts.get(kind, 0) >= 1, kind
    discarded = (counts.get(p.RejectKind.BURST_TAINTED, 0)
                 + counts.get(p.RejectKind.BURST_INCOMPLETE, 0)
                 + counts.get(p.RejectKind.BURST_DUPLICATE, 0))
    assert discarded >= n_bad - 3  # garbage can by chance be a valid frame
    # clean bursts still arrive and the posture never jumped to a corrupt value (hip 150)
    assert rig.driver.stats.bursts > bursts_before
    latest = rig.driver.latest_feedback
    assert latest is not None and np.all(np.abs(latest.angles_deg) < 106)


def test_interface_down_is_reported_holds_and_reopens() -> None:
    r = make_rig(feedback_timeout_s=0.5, bus_retry_period_s=0.05)
    try:
        r.driver.start()
        r.cycles(2)
        r.driver.bus.shutdown()  # python-can: any operation now raises CanOperationError
        sent = r.driver.send_setpoints(r.sim.angle_deg)
        assert sent is False
        assert r.driver.mode is d.DriveMode.HOLD
        cycles = r.run_until(lambda c: any(isinstance(e, d.InterfaceUp) for e in c.events))
        kinds = [type(e) for c in cycles for e in c.events]
        assert kinds.index(d.BusError) < kinds.index(d.InterfaceDown) < kinds.index(
            d.InterfaceUp)
        assert r.driver.stats.bus_reopens >= 1
        assert cycles[-1].mode is d.DriveMode.HOLD, "the bus coming back never moves"
        r.cycles(3)
        assert r.driver.mode is d.DriveMode.HOLD
    finally:
        close(r)


# --- simulator semantics ------------------------------------------------------------------

def _sim_only(posture: str = "stand") -> tuple[H3Simulator, can.BusABC, can.BusABC]:
    ch = f"simonly{next(_channels)}"
    sb, hb = (can.Bus(interface="virtual", channel=ch) for _ in range(2))
    return simulator_from_config(sb, posture), sb, hb


def _cmd(sim: H3Simulator, frame: p.Frame) -> None:
    sim.handle(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                           is_extended_id=False))


def test_simulator_clamps_to_accepted_angles_and_holds_when_setpoints_stop() -> None:
    sim, sb, hb = _sim_only()
    try:
        _cmd(sim, p.encode_max_angles_accepted([10, 100, 25, 100, 100, 25]))
        _cmd(sim, p.encode_position_setpoint([0] * 6))
        _cmd(sim, p.encode_control_type(p.ControlType.POSITION))
        _cmd(sim, p.encode_position_setpoint([40, 0, 0, 0, 0, 0]))
        assert sim.stats.setpoints_outside_accepted == 1
        for _ in range(4):  # 40 ms: setpoint still fresh (timeout 50 ms)
            sim.tick()
        time.sleep(0.06)  # setpoints stop
        for _ in range(60):
            sim.tick()
        assert sim.stats.setpoint_timeouts == 1
        assert sim.angle_deg[0] < 10.0 + 1e-6, "clamped to the accepted max of 10"
        held = sim.angle_deg[0]
        for _ in range(30):
            sim.tick()
        assert abs(sim.angle_deg[0] - held) < 0.5, "holds after the timeout"
    finally:
        sb.shutdown()
        hb.shutdown()


def test_simulator_limp_sags_and_hold_does_not() -> None:
    sim, sb, hb = _sim_only("stand")
    try:
        for _ in range(50):
            sim.tick()
        assert np.allclose(sim.angle_deg, 0.0, atol=1e-6), "hold (5) keeps the posture"
        _cmd(sim, p.encode_control_type(p.ControlType.DISABLED))
        for _ in range(100):  # 1 s limp
            sim.tick()
        assert sim.angle_deg[1] > 10.0 and sim.angle_deg[4] > 10.0, "knees buckle when limp"
    finally:
        sb.shutdown()
        hb.shutdown()


def test_simulator_is_silent_until_a_communication_mode_is_commanded() -> None:
    sim, sb, hb = _sim_only()
    try:
        sim.tick()
        assert hb.recv(0.02) is None
        _cmd(sim, p.encode_communication_mode(1))
        sim.tick()
        low = [hb.recv(0.05) for _ in range(5)]
        assert [m.arbitration_id for m in low if m] == [110, 120, 130, 140, 150]
        _cmd(sim, p.encode_communication_mode(3))
        sim.tick()
        high = [hb.recv(0.05) for _ in range(10)]
        assert [m.arbitration_id for m in high if m] == list(range(50, 60))
    finally:
        sb.shutdown()
        hb.shutdown()


def test_frozen_joint_does_not_follow() -> None:
    sim, sb, hb = _sim_only()
    try:
        sim.freeze_joint(2)
        _cmd(sim, p.encode_position_setpoint([0] * 6))
        _cmd(sim, p.encode_control_type(p.ControlType.POSITION))
        for _ in range(20):
            _cmd(sim, p.encode_position_setpoint([10, 10, 10, 10, 10, 10]))
            sim.tick()
        a = sim.angle_deg
        assert a[2] == 0.0 and a[0] > 5.0
    finally:
        sb.shutdown()
        hb.shutdown()


def test_control_messages_are_validated() -> None:
    sim, sb, hb = _sim_only()
    try:
        for raw in (b"", b"{", b"[]", b'{"fault": 3}', b'{"fault": "explode"}',
                    b'{"fault": "freeze_joint", "joint": "xx"}',
                    b'{"fault": "battery", "battery_v": 99}', b"\xff\xfe",
                    b'{"fault": "malformed", "kind": "nope"}', b"x" * 5000):
            reply = apply_control_message(sim, raw)
            assert reply["ok"] is False and reply["error"]
        ok = apply_control_message(sim, b'{"fault": "joint_failure", "joint": "lk"}')
        assert ok["ok"] and ok["status"]["exo_state"] == 25 and ok["status"]["frozen"][4]
        assert apply_control_message(sim, b'{"fault": "clear"}')["status"]["exo_state"] == 0
    finally:
        sb.shutdown()
        hb.shutdown()


def test_control_socket_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from appliance.can.h3_simulator import ControlServer, send_control

    sim, sb, hb = _sim_only()
    server = ControlServer(sim, tmp_path / "sim.sock")
    server.start()
    try:
        assert (tmp_path / "sim.sock").stat().st_mode & 0o777 == 0o600
        reply = send_control(tmp_path / "sim.sock", {"fault": "drop_feedback",
                                                      "duration_s": 5})
        assert reply["ok"] and reply["status"]["dropping_feedback"] is True
        reply = send_control(tmp_path / "sim.sock", {"fault": "nonsense"})
        assert reply["ok"] is False
    finally:
        server.close()
        sb.shutdown()
        hb.shutdown()


def test_hold_from_another_thread_is_never_followed_by_a_setpoint(rig: Rig) -> None:
    fb = rig.driver.start()
    q = np.array(fb.angles_deg, dtype=float)
    t0 = time.time()
    stop = threading.Event()

    def loop() -> None:
        while not stop.is_set():
            rig.driver.send_setpoints(q)  # as fast as possible: worst case for the race

    worker = threading.Thread(target=loop)
    worker.start()
    time.sleep(0.05)
    rig.driver.hold()  # the e-stop button's thread
    time.sleep(0.05)
    stop.set()
    worker.join()
    time.sleep(0.05)
    host = rig.wire.host_frames(t0)
    ids = [f[1] for f in host]
    i_hold = next(i for i, f in enumerate(host) if f[1] == 71 and f[2] == bytes([5] * 6))
    assert ids[:i_hold].count(72) > 10, "setpoints were flowing before the e-stop"
    assert 72 not in ids[i_hold:]


def test_simulator_never_targets_a_stale_setpoint() -> None:
    sim, sb, hb = _sim_only("stand")
    try:
        _cmd(sim, p.encode_position_setpoint([10] * 6))  # arrives while holding
        time.sleep(0.08)  # older than the 50 ms setpoint timeout
        _cmd(sim, p.encode_control_type(p.ControlType.POSITION))
        for _ in range(30):
            sim.tick()
        assert np.allclose(sim.angle_deg, 0.0, atol=1e-6), "held, did not jump to 10"
        _cmd(sim, p.encode_position_setpoint([2] * 6))
        for _ in range(30):
            _cmd(sim, p.encode_position_setpoint([2] * 6))
            sim.tick()
        assert np.allclose(sim.angle_deg, 2.0, atol=0.2), "follows fresh setpoints"
    finally:
        sb.shutdown()
        hb.shutdown()


def test_a_backlog_of_bursts_yields_the_newest() -> None:
    ch = f"backlog{next(_channels)}"
    host, exo = (can.Bus(interface="virtual", channel=ch) for _ in range(2))
    try:
        drv = d.H3Driver(host, driver_config())
        for k in range(5):  # five cycles queued while the loop was stalled
            for f in [*(p.encode_leg_triplet(i, float(k), 0.0, 0.0) for i in range(50, 58)),
                      p.encode_foot_switches((0, 0, 0, 0), 19.2), p.encode_status(0, k / 100)]:
                exo.send(can.Message(arbitration_id=f.arbitration_id, data=f.data,
                                     is_extended_id=False))
        c = drv.wait_cycle()
        assert c.feedback is not None and c.feedback.angles_deg[0] == 4.0
        assert drv.stats.stale_bursts_skipped == 4
    finally:
        host.shutdown()
        exo.shutdown()


def test_startup_with_a_failed_joint_stays_holding() -> None:
    r = make_rig()
    try:
        r.sim.fail_joint(0)
        with pytest.raises(d.StartupError, match="state 21"):
            r.driver.start()
        time.sleep(0.05)
        assert sent_setpoints(r) == []
        assert r.sim.control_types == [p.ControlType.STOPPED] * 6
    finally:
        close(r)
