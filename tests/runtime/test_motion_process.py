"""The motion process end to end on the virtual bus: the real driver, the real simulator,
the real socket and gpiozero's MockFactory."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from appliance.can.h3_simulator import DEFAULT_MAX_ACCEPTED_DEG, DEFAULT_MIN_ACCEPTED_DEG
from appliance.cli import main as cli_main
from appliance.runtime.run_log import read_run_log
from tests.runtime.rig import Rig, is_hold_frame


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    r = Rig(tmp_path)
    yield r
    r.close()


def _stand_up(rig: Rig) -> None:
    rig.heartbeats()
    rig.say("stand")
    assert rig.process.intents[-1].accepted, rig.process.intents[-1].reason
    rig.wait_state("stand", 8.0)


def test_sit_stand_walk_stop_sit_by_intents(rig: Rig) -> None:
    assert rig.state == "sit"  # inferred from the simulator's measured angles
    _stand_up(rig)
    rig.say("walk")
    rig.wait_state("walk", 4.0)
    time.sleep(1.0)
    rig.say("speed_up")
    rig.say("stop")
    rig.wait_state("stand", 8.0)
    rig.say("sit")
    rig.wait_state("sit", 8.0)
    assert [r.accepted for r in rig.process.intents] == [True] * 5
    sp = rig.recorder.setpoints()
    assert len(sp) > 500  # ~100 Hz for the whole scenario
    assert np.all(sp >= np.array(DEFAULT_MIN_ACCEPTED_DEG)) and np.all(
        sp <= np.array(DEFAULT_MAX_ACCEPTED_DEG))
    assert np.max(np.abs(np.diff(sp, axis=0))) <= 3  # never a jump
    stats = rig.process.stats
    assert stats.faults == 0, rig.process.stats.events
    assert stats.burst_ticks > 0.9 * stats.ticks  # clocked by the H3's bursts


def test_estop_holds_within_a_cycle_latches_and_reset_never_moves(rig: Rig) -> None:
    _stand_up(rig)
    rig.say("walk")
    rig.wait_state("walk", 4.0)
    event, seen = rig.recorder.expect(is_hold_frame)
    pin = rig.pins.pin(rig.config.gpio.estop_pin)
    pressed: list[float] = []

    def press() -> None:  # from another thread, as lgpio's callback thread would
        pressed.append(time.perf_counter())
        pin.drive_low()

    threading.Thread(target=press).start()
    assert event.wait(1.0)
    latency = seen[0] - pressed[0]
    assert latency <= 0.010, f"hold frame {latency * 1e3:.1f} ms after the press"
    pin.drive_high()
    rig.wait_state("held", 0.5)
    assert rig.process.estop_latched
    rig.say("walk")
    assert not rig.process.intents[-1].accepted
    assert "e-stop" in rig.process.intents[-1].reason
    n_setpoints = len(rig.recorder.setpoints())
    time.sleep(0.3)
    assert len(rig.recorder.setpoints()) == n_setpoints  # nothing but hold while latched
    angles_before = rig.sim.angle_deg.copy()
    assert cli_main(["reset", "--socket", str(rig.socket_path)]) == 0
    rig.wait_for(lambda: not rig.process.estop_latched, 1.0, "reset applied")
    time.sleep(0.5)
    assert np.max(np.abs(rig.sim.angle_deg - angles_before)) < 1.0  # a reset never moves
    assert rig.state in ("held", "stand")  # mid-stride: posture unknown, still holding


def test_long_press_resets(rig: Rig) -> None:
    pin = rig.pins.pin(rig.config.gpio.estop_pin)
    pin.drive_low()
    rig.wait_state("held", 0.5)
    time.sleep(rig.config.gpio.reset_hold_s + 0.1)
    assert rig.process.estop_latched  # still pressed: no reset
    pin.drive_high()
    rig.wait_for(lambda: rig.state == "sit", 1.0, "reset by long press")
    assert not rig.process.estop_latched


def test_feedback_loss_faults_and_needs_a_reset(rig: Rig) -> None:
    _stand_up(rig)
    event, _ = rig.recorder.expect(is_hold_frame)
    rig.sim.drop_feedback(0.6)
    assert event.wait(1.0)
    rig.wait_state("held", 0.5)
    time.sleep(0.8)  # feedback back, but the fault stays latched
    assert rig.state == "held"
    rig.say("sit")
    assert not rig.process.intents[-1].accepted
    rig.voice.send_control("reset")
    rig.wait_state("stand", 1.0)
    rig.say("sit")
    assert rig.process.intents[-1].accepted
    assert rig.process.stats.events["fault"] >= 1


def test_voice_silence_while_walking_stops_to_standing(rig: Rig) -> None:
    _stand_up(rig)
    rig.say("walk")
    rig.wait_state("walk", 4.0)
    rig.heartbeats(False)  # the voice process dies
    rig.wait_for(lambda: rig.state in ("completion", "stand"), 4.0, "controlled stop")
    assert rig.process.stats.events["voice_lost"] == 1
    rig.wait_state("stand", 6.0)
    # A caregiver's "walk" while the voice process is silent: the wearer could not say stop.
    assert cli_main(["send", "walk", "--socket", str(rig.socket_path)]) == 0
    rig.wait_for(lambda: rig.process.intents[-1].source == "caregiver", 1.0, "caregiver walk")
    assert not rig.process.intents[-1].accepted
    assert "heartbeat" in rig.process.intents[-1].reason


def test_restart_while_standing_holds_standing(tmp_path: Path) -> None:
    rig = Rig(tmp_path, posture="stand")
    try:
        assert rig.state == "stand"
        angles = rig.sim.angle_deg.copy()
        time.sleep(1.0)
        assert np.max(np.abs(rig.sim.angle_deg - angles)) < 1.0
        sp = rig.recorder.setpoints()
        assert len(sp) and np.all(np.abs(sp - sp[0]) <= 1)
    finally:
        rig.close()


def test_run_log_records_ticks_and_events_and_plots(rig: Rig, tmp_path: Path) -> None:
    # some ticks in sit first: on a loaded host the loop may start only as "stand" arrives
    rig.wait_for(lambda: rig.process.stats.ticks >= 20, 5.0, "loop running")
    _stand_up(rig)
    # On disk without closing (flushed every second; allow for a loaded test host's fsync).
    rig.wait_for(lambda: "accepted" in {k for _, k, _ in read_run_log([rig.run_log_path]).events},
                 3.0, "run log flushed")
    data = read_run_log([rig.run_log_path])
    assert data.t_s.size > 100
    assert {"accepted", "state", "start"} <= {kind for _, kind, _ in data.events}
    assert set(data.state) >= {"sit", "standing_up"}
    assert data.omega_rad_s is not None and data.r is not None  # v2: the CPG's values too
    assert data.omega_rad_s.shape == data.t_s.shape and (data.r > 0).all()
    out = tmp_path / "run.png"
    assert cli_main(["plot", str(rig.run_log_path), "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000


def test_run_log_v1_files_still_read_without_cpg_values(tmp_path: Path) -> None:
    path = tmp_path / "old.log"
    tick = "\t".join(["T", "0.010", "sit", "0", *["1.0"] * 6, *["2.0"] * 6])
    path.write_text("# exovoice run log v1 joints=rh,rk,ra,lh,lk,la\n" + tick + "\n"
                    + "E\t0.020\taccepted\tstand from voice in sit\n")
    data = read_run_log([path])
    assert data.t_s.tolist() == [0.01] and data.q_meas_deg[0].tolist() == [2.0] * 6
    assert data.omega_rad_s is None and data.r is None
    assert data.events == [(0.02, "accepted", "stand from voice in sit")]
