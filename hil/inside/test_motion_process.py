"""``exovoice motion`` driving ``exovoice sim-exo`` over vcan: the appliance's own processes,
checked on the wire with ``candump`` and in the motion process's run log.

One rig for the module (process starts cost seconds in the VM). The tests run in file order
and each first brings the rig to the state it needs through the same intents and resets a
caregiver would use, so a failure in one is reported by name and does not hide the others.
"""

from __future__ import annotations

import itertools
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator

import pytest

from hil.inside import simctl, vcan
from hil.inside.processes import START_TIMEOUT_S, wait_for
from hil.inside.rig import Rig
from hil.inside.wire import (
    COMMUNICATION_MODE,
    CONTROL_TYPE,
    HOLD,
    HOST_IDS,
    LIMP,
    MAX_ANGLES,
    MIN_ANGLES,
    POSITION,
    POSITION_SETPOINT,
    STATUS,
    WireFrame,
)

# The accepted angles the shipped [motion.limits] give (hip/knee/ankle, wire order).
MIN_ACCEPTED = (-25, 0, -25, -25, 0, -25)
MAX_ACCEPTED = (100, 100, 25, 100, 100, 25)
SIT_DEG = (85, 90, 5, 85, 90, 5)
MAX_STEP_DEG = 2.0  # [motion.limits] max_step_deg per tick
QUANTUM_DEG = 1.0  # setpoints are whole degrees on the wire
WALKING = {"initiation", "walk", "completion"}
Measured = Callable[[str, float, str], None]

def motion_command_available() -> bool:
    from appliance.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return "motion" in (sub.choices or {})


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    if not motion_command_available():
        pytest.skip("`exovoice motion` is not in the CLI yet (appliance/runtime/cli.py)")
    r = Rig(tmp_path_factory.mktemp("rig"))
    try:
        r.start(posture="sit")  # the shipped configuration, timeouts included
        yield r
    finally:
        r.close()


# -- helpers -------------------------------------------------------------------------------
def host_frames(frames: list[WireFrame]) -> list[WireFrame]:
    return [f for f in frames if f.can_id in HOST_IDS and not f.extended]


def setpoints(frames: list[WireFrame]) -> list[tuple[int, ...]]:
    return [f.int8s for f in frames if f.can_id == POSITION_SETPOINT]


def control_types(frames: list[WireFrame]) -> list[tuple[int, ...]]:
    return [tuple(f.data) for f in frames if f.can_id == CONTROL_TYPE]


def assert_setpoints_safe(frames: list[WireFrame]) -> None:
    """Every setpoint inside the accepted angles, every change within the step limit, never
    a limp (type 0) command."""
    sps = setpoints(frames)
    assert sps or control_types(frames), "no commands captured: nothing to check"
    for sp in sps:
        assert len(sp) == 6
        for j in range(6):
            assert MIN_ACCEPTED[j] <= sp[j] <= MAX_ACCEPTED[j], f"setpoint {sp} joint {j}"
    for a, b in itertools.pairwise(sps):
        step = max(abs(x - y) for x, y in zip(a, b, strict=True))
        assert step <= MAX_STEP_DEG + QUANTUM_DEG, f"jump {a} -> {b}"
    for types in control_types(frames):
        assert LIMP not in types, f"limp control type sent: {types}"


def ensure_state(rig: Rig, wanted: str) -> None:
    """Bring the rig to "sit" or "stand" the way a caregiver would: reset, then intents."""
    state = rig.log_since_start().last_state()
    if state == "held":
        rig.send("reset")
        time.sleep(1.0)
        state = rig.wait_state_in({"sit", "stand", "held"}).last_state()
    if state in WALKING:
        rig.send("stop")
        state = rig.wait_state("stand").last_state()
    if state != wanted:
        rig.send("stand" if wanted == "stand" else "sit")
        rig.wait_state(wanted)


def start_walking(rig: Rig) -> None:
    """From standing: a live voice heartbeat (walking needs one), then "walk" from the voice."""
    rig.start_heartbeat()
    rig.send("walk", source="voice")
    rig.wait_state("walk")


def frames_between(rig: Rig, start: int) -> list[WireFrame]:
    return rig.frames()[start:]


# -- tests ---------------------------------------------------------------------------------
def test_startup_sequence_on_the_wire(rig: Rig) -> None:
    frames = host_frames(rig.frames())
    assert frames, "the motion process sent nothing"
    first = frames[0]
    assert (first.can_id, tuple(first.data)) == (CONTROL_TYPE, (HOLD,) * 6), "hold first"
    ids = [f.can_id for f in frames]
    first_sp = ids.index(POSITION_SETPOINT)
    before = frames[:first_sp]
    assert any(f.can_id == COMMUNICATION_MODE and f.data[0] == 3 for f in before)
    assert any(f.can_id == MIN_ANGLES and f.int8s == MIN_ACCEPTED for f in before)
    assert any(f.can_id == MAX_ANGLES and f.int8s == MAX_ACCEPTED for f in before)
    assert not any(f.can_id == CONTROL_TYPE and POSITION in f.data for f in before), (
        "position control enabled before a setpoint"
    )
    start_sp = frames[first_sp].int8s
    assert max(abs(a - b) for a, b in zip(start_sp, SIT_DEG, strict=True)) <= 1, start_sp
    enable = next(i for i, f in enumerate(frames)
                  if f.can_id == CONTROL_TYPE and tuple(f.data) == (POSITION,) * 6)
    assert enable > first_sp, "setpoint must precede position control (never a jump)"
    # feedback was read before anything but hold was commanded
    all_frames = rig.frames()
    t_enable = frames[enable].t_s
    assert any(f.can_id == STATUS and f.t_s < t_enable for f in all_frames)
    assert rig.log_since_start().last_state() == "sit"


def test_stand_walk_stop_sit_by_intents(rig: Rig, measured: Measured) -> None:
    ensure_state(rig, "sit")
    start = len(rig.frames())
    # the first intent through the real command line, as a caregiver would type it
    done = subprocess.run(
        [sys.executable, "-m", "appliance.cli", "send", "stand", "--socket",
         str(rig.socket_path)], capture_output=True, text=True, timeout=START_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    rig.wait_state("stand")
    angles = rig.sim_angles()
    assert max(abs(a) for a in angles) < 5.0, f"not standing: {angles}"

    start_walking(rig)
    walk_start = len(rig.frames())
    time.sleep(2.5)  # more than half a gait cycle at omega0 = pi/2
    walk_frames = frames_between(rig, walk_start)
    rig.send("stop", source="voice")
    rig.wait_state("stand")
    rig.send("sit", source="voice")
    rig.wait_state("sit")
    rig.stop_heartbeat()

    log = rig.log_since_start()
    seq = log.states()
    expected = ["standing_up", "stand", "initiation", "walk", "completion", "stand",
                "sitting_down", "sit"]
    it = iter(seq)
    assert all(any(s == e for s in it) for e in expected), f"states {seq}"
    assert "held" not in seq[seq.index("standing_up"):], f"a fault on the way: {seq}"

    frames = frames_between(rig, start)
    assert_setpoints_safe(frames)
    walk_sps = [f for f in walk_frames if f.can_id == POSITION_SETPOINT]
    assert len({f.int8s for f in walk_sps}) > 10, "the legs did not move while walking"
    gaps = [b.t_s - a.t_s for a, b in itertools.pairwise(walk_sps)]
    rate = len(gaps) / sum(gaps)
    measured("setpoint frame rate while walking (VM)", rate, "Hz")
    measured("setpoint interval p50 while walking (VM)", statistics.median(gaps) * 1e3, "ms")
    measured("setpoint interval max while walking (VM)", max(gaps) * 1e3, "ms")
    bursts = [f for f in walk_frames if f.can_id == STATUS]
    # clocked by the H3: one setpoint per status burst (a few may be skipped or doubled)
    assert abs(len(walk_sps) - len(bursts)) <= max(3, len(bursts) // 10), (
        len(walk_sps), len(bursts))
    angles = rig.sim_angles()
    assert max(abs(a - b) for a, b in zip(angles, SIT_DEG, strict=True)) < 5.0, angles


def test_voice_process_killed_mid_walk_controlled_stop(rig: Rig) -> None:
    ensure_state(rig, "stand")
    start_walking(rig)
    time.sleep(1.0)
    start = len(rig.frames())
    assert rig.heartbeat is not None
    rig.heartbeat.kill()  # SIGKILL: no goodbye message, the heartbeat just stops
    t_kill = time.monotonic()
    rig.heartbeat = None
    log = rig.wait_state("stand", timeout_s=60)
    assert time.monotonic() - t_kill > 1.5, "stopped before the heartbeat timeout (2 s)"
    kinds = log.event_kinds()
    assert "voice_lost" in kinds, kinds
    tail = log.states()[log.states().index("walk"):]
    assert "completion" in tail and "held" not in tail, f"not a controlled stop: {tail}"
    assert_setpoints_safe(frames_between(rig, start))
    assert max(abs(a) for a in rig.sim_angles()) < 5.0
    # without a voice heartbeat the wearer could not say "stop": walking is refused
    rig.send("walk", source="caregiver")
    time.sleep(1.5)
    assert rig.log_since_start().last_state() == "stand"


def test_feedback_loss_holds_until_reset(rig: Rig, measured: Measured) -> None:
    ensure_state(rig, "stand")
    start = len(rig.frames())
    assert simctl.control(rig.control, "drop_feedback")["ok"]
    t_drop = time.monotonic()
    try:
        wait_for(lambda: any(f.can_id == CONTROL_TYPE and tuple(f.data) == (HOLD,) * 6
                             for f in frames_between(rig, start)), 30, "hold frame on the wire",
                 watch=[rig.motion] if rig.motion else [])  # fmt: skip
        frames = frames_between(rig, start)
        last_burst = max((f.t_s for f in frames if f.can_id == STATUS), default=None)
        hold_t = next(f.t_s for f in frames
                      if f.can_id == CONTROL_TYPE and tuple(f.data) == (HOLD,) * 6)
        if last_burst is not None:
            measured("last status burst -> hold frame (VM)", (hold_t - last_burst) * 1e3, "ms")
        rig.wait_state("held", timeout_s=30)
        measured("feedback dropped -> state held (VM, incl. log flush)",
                 time.monotonic() - t_drop, "s")
    finally:
        assert simctl.control(rig.control, "restore_feedback")["ok"]
    restored = len(rig.frames())
    time.sleep(2.0)
    after = frames_between(rig, restored)
    assert any(f.can_id == STATUS for f in after), "feedback did not come back"
    assert not any(f.can_id == CONTROL_TYPE and POSITION in f.data for f in after), (
        "position control re-enabled without a reset")
    rig.send("sit")
    time.sleep(1.5)
    assert rig.log_since_start().last_state() == "held", "an intent moved a latched fault"
    # `exovoice reset`, the real command line
    before_reset = len(rig.frames())
    done = subprocess.run(
        [sys.executable, "-m", "appliance.cli", "reset", "--socket", str(rig.socket_path)],
        capture_output=True, text=True, timeout=START_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    rig.wait_state("stand", timeout_s=30)
    frames = frames_between(rig, before_reset)
    assert_setpoints_safe(frames)
    sps = setpoints(frames)
    assert sps and max(abs(v) for v in sps[0]) <= 2, f"reset moved the legs: {sps[:3]}"


def test_interface_down_and_up_holds_until_reset(rig: Rig) -> None:
    ensure_state(rig, "stand")
    vcan.set_down(rig.channel)
    try:
        time.sleep(1.5)
        assert rig.motion is not None and rig.motion.alive(), rig.describe()
    finally:
        vcan.set_up(rig.channel)
    assert rig.dump is not None
    rig.dump.restart()  # candump itself exits with "Network is down"
    up = len(rig.frames())
    rig.wait_state("held", timeout_s=30)
    time.sleep(2.0)
    after = frames_between(rig, up)
    assert any(f.can_id == STATUS for f in after), "the simulator did not come back"
    assert not any(f.can_id == CONTROL_TYPE and POSITION in f.data for f in after), (
        "position control re-enabled without a reset")
    assert rig.motion.alive() and rig.sim is not None and rig.sim.alive(), rig.describe()
    rig.send("reset")
    rig.wait_state("stand", timeout_s=30)
    assert_setpoints_safe(frames_between(rig, up))


@pytest.mark.parametrize("kind", ["wrong_dlc", "garbage", "extended_id", "unknown_id",
                                  "duplicate", "missing", "angle_out_of_range",
                                  "velocity_out_of_range", "bad_status"])
def test_malformed_feedback_never_moves_or_crashes(rig: Rig, kind: str) -> None:
    ensure_state(rig, "stand")
    before = rig.sim_angles()
    start = len(rig.frames())
    assert simctl.control(rig.control, "malformed", kind=kind, count=5)["ok"]
    time.sleep(0.6)
    assert rig.motion is not None and rig.motion.alive(), rig.describe()
    frames = frames_between(rig, start)
    assert sum(f.can_id == STATUS for f in frames) >= 25, "too little feedback captured"
    assert_setpoints_safe(frames)
    sps = setpoints(frames)
    held = any(f.can_id == CONTROL_TYPE and tuple(f.data) == (HOLD,) * 6 for f in frames)
    assert sps or held, "neither setpoints nor a hold: the loop stopped commanding"
    assert all(max(abs(v) for v in sp) <= 1 for sp in sps), f"moved: {set(sps)}"
    after = rig.sim_angles()
    assert max(abs(a - b) for a, b in zip(after, before, strict=True)) < 1.5
    assert rig.log_since_start().last_state() in ("stand", "held")


def test_motion_killed_mid_walk_restarts_holding_never_resumes(rig: Rig) -> None:
    ensure_state(rig, "stand")
    start_walking(rig)
    time.sleep(1.5)
    assert rig.motion is not None
    rig.motion.kill()
    time.sleep(1.0)  # the simulator times out on setpoints and holds where the legs are
    frozen = rig.sim_angles()
    restart = len(rig.frames())
    rig.start_motion()  # the heartbeat keeps running: a live voice process must not resume
    time.sleep(3.0)
    frames = frames_between(rig, restart)
    hf = host_frames(frames)
    assert hf and (hf[0].can_id, tuple(hf[0].data)) == (CONTROL_TYPE, (HOLD,) * 6)
    assert_setpoints_safe(frames)
    states = set(rig.log_since_start().states())
    assert not states & WALKING, f"the restarted process resumed walking: {states}"
    now = rig.sim_angles()
    assert max(abs(a - b) for a, b in zip(now, frozen, strict=True)) < 2.0, (frozen, now)
    rig.stop_heartbeat(signal.SIGTERM)

