"""``exovoice sim-exo`` on vcan: the simulated H3 as the motion process will see it on the wire.

One simulator process for the module (a Python start costs seconds in the VM); every test
checks frames captured with can-utils' ``candump`` and decoded from the H3 facts, and drives
the simulator the way the host does (``cansend``, python-can, kernel BCM cyclic sends).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import can
import pytest

from hil.inside import simctl, vcan
from hil.inside.processes import START_TIMEOUT_S, ExovoiceProcess, wait_for
from hil.inside.wire import (
    COMMUNICATION_MODE,
    CONTROL_TYPE,
    FEEDBACK_IDS,
    HOLD,
    HOST_IDS,
    POSITION,
    POSITION_SETPOINT,
    STATUS,
    Candump,
    WireFrame,
    bursts,
    cansend,
)

SIT_DEG = (85.0, 90.0, 5.0)  # hip, knee, ankle of the shipped profile's seated posture
HIP_MAX_ACCEPTED_DEG = 100


@dataclass
class Sim:
    channel: str
    control: Path
    process: ExovoiceProcess
    dump: Candump
    frames_before_mode: list[WireFrame]


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Sim]:
    tmp = tmp_path_factory.mktemp("sim")
    vcan.load_module()
    channel = vcan.unused_name()
    vcan.create(channel)
    dump = Candump(channel, tmp / "candump.log")
    control = tmp / "sim.sock"
    proc = ExovoiceProcess("sim-exo", ["sim-exo", "--channel", channel, "--control",
                                       str(control)], tmp / "sim.log")  # fmt: skip
    try:
        wait_for(lambda: simctl.answers(control), START_TIMEOUT_S, "sim-exo control socket",
                 watch=[proc])  # fmt: skip
        time.sleep(0.5)
        yield Sim(channel, control, proc, dump, dump.frames())
    finally:
        code = proc.stop()
        dump.stop()
        vcan.delete(channel)
    assert code == 0, proc.describe()


def select_high_resolution(sim: Sim) -> None:
    cansend(sim.channel, COMMUNICATION_MODE, bytes([3, 0, 0, 0, 0, 0]))
    wait_for(lambda: simctl.status(sim.control)["comm_mode"] == 3, 10, "high-resolution mode")


def frames_during(sim: Sim, seconds: float) -> list[WireFrame]:
    start = len(sim.dump.frames())
    time.sleep(seconds)
    return sim.dump.frames()[start:]


def angles_deg(frame: WireFrame) -> tuple[float, ...]:
    return tuple(v / 10 for v in struct.unpack("<3h", frame.data))


def test_silent_until_a_communication_mode_is_selected(sim: Sim) -> None:
    assert sim.frames_before_mode == [], sim.frames_before_mode[:5]


def test_high_resolution_bursts_ordered_and_periodic(
    sim: Sim, measured: Callable[[str, float, str], None]
) -> None:
    select_high_resolution(sim)
    frames = frames_during(sim, 2.0)
    complete = bursts(frames)[1:]  # the first may have started before the capture window
    assert len(complete) >= 20, f"only {len(complete)} bursts in 2 s"
    for burst in complete:
        assert [f.can_id for f in burst] == list(range(50, 60)), "burst not 50..59, 59 last"
        assert all(len(f.data) == 6 and not f.extended for f in burst)
    first = complete[0]
    assert angles_deg(first[0]) == pytest.approx(SIT_DEG, abs=0.5)  # right leg seated
    assert angles_deg(first[1]) == pytest.approx(SIT_DEG, abs=0.5)  # left leg seated
    span_s = complete[-1][-1].t_s - complete[0][-1].t_s
    rate_hz = (len(complete) - 1) / span_s
    measured("sim-exo status burst rate in the VM", rate_hz, "Hz")
    # 100 Hz on real hardware; a Python loop under software emulation manages less, but a
    # burst rate far below this would make every feedback-timeout test meaningless.
    assert rate_hz > 25, f"burst rate {rate_hz:.1f} Hz"


def test_own_clamp_to_accepted_angles_and_hold_when_setpoints_stop(sim: Sim) -> None:
    select_high_resolution(sim)
    sit = [round(v) for v in SIT_DEG] * 2
    bus = can.Bus(interface="socketcan", channel=sim.channel)
    try:
        start = can.Message(arbitration_id=POSITION_SETPOINT, is_extended_id=False,
                            data=struct.pack("6b", *sit))  # fmt: skip
        bus.send(start)
        bus.send(can.Message(arbitration_id=CONTROL_TYPE, is_extended_id=False,
                             data=bytes([POSITION] * 6)))  # fmt: skip
        # Ask for 127 degrees of hip flexion, every 10 ms from the kernel's BCM timer:
        # beyond the accepted 100, so the simulator must clamp.
        too_far = list(sit)
        too_far[0] = too_far[3] = 127
        task = bus.send_periodic(
            can.Message(arbitration_id=POSITION_SETPOINT, is_extended_id=False,
                        data=struct.pack("6b", *too_far)), 0.01)  # fmt: skip
        try:
            wait_for(lambda: simctl.status(sim.control)["angle_deg"][0] > 99.0, 30,
                     "right hip near its accepted maximum")  # fmt: skip
            time.sleep(0.5)
            state = simctl.status(sim.control)
            assert state["control_types"] == [POSITION] * 6
            assert max(state["angle_deg"][0], state["angle_deg"][3]) <= HIP_MAX_ACCEPTED_DEG + 0.5
            assert state["setpoints_outside_accepted"] > 0
            hip_on_wire = [angles_deg(f)[0] for f in frames_during(sim, 0.5)
                           if f.can_id in (50, 51)]  # fmt: skip
            assert hip_on_wire and max(hip_on_wire) <= HIP_MAX_ACCEPTED_DEG + 0.5
        finally:
            task.stop()
        timeouts_before = simctl.status(sim.control)["setpoint_timeouts"]
        wait_for(lambda: simctl.status(sim.control)["setpoint_timeouts"] > timeouts_before, 10,
                 "simulator noticing that setpoints stopped")  # fmt: skip
        held = simctl.status(sim.control)["angle_deg"]
        time.sleep(0.5)
        assert simctl.status(sim.control)["angle_deg"] == pytest.approx(held, abs=0.5)
    finally:
        bus.send(can.Message(arbitration_id=CONTROL_TYPE, is_extended_id=False,
                             data=bytes([HOLD] * 6)))  # fmt: skip
        bus.shutdown()


def test_dropped_feedback_silences_the_bus_until_restored(sim: Sim) -> None:
    select_high_resolution(sim)
    assert simctl.control(sim.control, "drop_feedback")["ok"]
    time.sleep(0.3)  # a burst may be in flight
    silent = [f for f in frames_during(sim, 1.0) if f.can_id in FEEDBACK_IDS]
    assert simctl.control(sim.control, "restore_feedback")["ok"]
    assert silent == []
    back = bursts(frames_during(sim, 1.0))
    assert len(back) >= 5


def test_joint_failure_is_reported_in_the_status_frame(sim: Sim) -> None:
    select_high_resolution(sim)
    assert simctl.control(sim.control, "joint_failure", joint="lk")["ok"]
    try:
        states = {f.data[0] for f in frames_during(sim, 0.5) if f.can_id == STATUS}
        assert 25 in states  # 21-26: failure of RH, RK, RA, LH, LK, LA
    finally:
        assert simctl.control(sim.control, "clear")["ok"]


@pytest.mark.parametrize(
    ("kind", "looks_wrong"),
    [
        ("wrong_dlc", lambda f: f.can_id in FEEDBACK_IDS and len(f.data) != 6),
        ("extended_id", lambda f: f.extended),
        ("unknown_id", lambda f: not f.extended and f.can_id not in FEEDBACK_IDS
         and f.can_id not in HOST_IDS),
        # beyond every joint's mechanical range (hip flexion stops at 105 degrees)
        ("angle_out_of_range", lambda f: f.can_id in (50, 51) and len(f.data) == 6
         and max(abs(a) for a in angles_deg(f)) > 110),
    ],
)
def test_malformed_frames_go_out_on_the_wire(
    sim: Sim, kind: str, looks_wrong: Callable[[WireFrame], bool]
) -> None:
    select_high_resolution(sim)
    before = len(sim.dump.frames())
    reply = simctl.control(sim.control, "malformed", kind=kind, count=3)
    assert reply["ok"], reply
    wait_for(lambda: any(looks_wrong(f) for f in sim.dump.frames()[before:]), 10,
             f"a {kind} frame on the wire")  # fmt: skip
    assert simctl.status(sim.control)["malformed_sent"].get(kind, 0) >= 1


def test_bad_control_messages_are_refused_not_fatal(sim: Sim) -> None:
    reply = simctl.control(sim.control, "malformed", kind="no-such-kind")
    assert reply["ok"] is False and "kind" in reply["error"]
    reply = simctl.control(sim.control, "freeze_joint", joint="elbow")
    assert reply["ok"] is False
    assert sim.process.alive()
    assert simctl.status(sim.control)["comm_mode"] in (0, 3)
