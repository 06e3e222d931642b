"""Every (state, intent) pair, and the controller's safety behaviour around the FSM."""

from __future__ import annotations

import numpy as np
import pytest

from appliance.motion.controller import MotionController
from appliance.motion.fsm import INTENTS, STATES, refusal_reason, state_diagram_mermaid
from tests.motion.conftest import Rig

# state -> {intent: resulting state} for every accepted pair; any pair not here is refused.
ACCEPTED = {
    "sit": {"stand": "standing_up", "maintain": "sit"},
    "standing_up": {"maintain": "standing_up"},
    "stand": {"sit": "sitting_down", "walk": "initiation", "maintain": "stand"},
    "sitting_down": {"maintain": "sitting_down"},
    "initiation": {"stop": "completion", "maintain": "initiation"},
    "walk": {"stop": "completion", "speed_up": "walk", "slow_down": "walk", "maintain": "walk"},
    "completion": {"maintain": "completion"},
    "held": {},  # latched: everything refused until reset
    "held_unlatched": {"stand": "standing_up", "sit": "sitting_down", "maintain": "held"},
}


def rig_in(cfg, state: str) -> Rig:
    if state == "held_unlatched":
        rig = Rig(cfg, np.array([40.0, 45, 3, 40, 45, 3]))  # half-way: neither sit nor stand
        assert rig.ctl.state == "held" and not rig.ctl.latched
        return rig
    start = np.zeros(6) if state in ("stand", "sitting_down", "initiation", "walk",
                                     "completion") else None
    rig = Rig(cfg, start)
    setup = {
        "standing_up": ["stand"], "sitting_down": ["sit"], "initiation": ["walk"],
        "walk": ["walk"], "completion": ["walk", "stop"],
    }.get(state, [])
    for intent in setup:
        assert rig.ctl.handle_intent(intent).accepted
        rig.run(2.5 if (state == "walk" or (intent == "walk" and "stop" in setup)) else 0.2)
    if state == "held":
        rig.ctl.fault("test fault")
    rig.run(0.05)
    assert rig.ctl.state == state
    return rig


@pytest.mark.parametrize("state", list(ACCEPTED))
@pytest.mark.parametrize("intent", [*INTENTS, "dance", "", None, 3])
def test_every_state_intent_pair(cfg, state: str, intent) -> None:
    rig = rig_in(cfg, state)
    before = rig.ctl.state
    result = rig.ctl.handle_intent(intent)
    expected = ACCEPTED[state].get(intent) if isinstance(intent, str) else None
    if expected is None:
        assert not result.accepted
        assert result.reason  # a reason, always
        assert rig.ctl.state == before
    else:
        assert result.accepted, result.reason
        assert rig.ctl.state == expected
    if isinstance(intent, str) and intent in INTENTS:
        table = refusal_reason(before, intent, latched=rig.ctl.latched)
        assert (table is None) == result.accepted or intent in ("speed_up", "slow_down")


def test_states_and_intents_complete() -> None:
    assert set(STATES) == {s for s in ACCEPTED if s != "held_unlatched"}
    diagram = state_diagram_mermaid()
    for s in STATES:
        assert s in diagram
    assert "stand --> initiation: walk" in diagram


def test_restart_infers_posture_and_holds_still(cfg) -> None:
    for start, state in ((None, "sit"), (np.zeros(6), "stand")):
        rig = Rig(cfg, start)
        assert rig.ctl.state == state
        q0 = rig.plant.angle_deg.copy()
        ticks = rig.run(3.0)
        assert all(t.state == state for t in ticks)
        assert np.max(np.abs(rig.plant.angle_deg - q0)) < 1e-9


def test_restart_near_but_not_at_posture_holds_measured_angles(cfg) -> None:
    start = np.array([2.0, 3.0, -1.0, 1.5, 2.5, 0.5])  # standing, a little off nominal
    rig = Rig(cfg, start)
    assert rig.ctl.state == "stand"
    rig.run(2.0)
    assert np.allclose(rig.plant.angle_deg, start)  # no drift to the nominal posture


def test_fault_latches_and_reset_never_moves(cfg) -> None:
    rig = Rig(cfg, np.zeros(6))
    rig.ctl.handle_intent("walk")
    rig.run(4.0)
    rig.ctl.fault("feedback lost")
    ticks = rig.run(0.5)
    assert all(t.hold for t in ticks)
    assert not rig.ctl.handle_intent("stop").accepted
    q_held = rig.plant.angle_deg.copy()
    result = rig.ctl.reset()
    assert result.accepted
    after = rig.run(2.0)
    assert rig.ctl.state == "held" or rig.ctl.state in ("sit", "stand")
    assert all(not t.state.startswith(("walk", "initiation")) for t in after)
    assert np.max(np.abs(rig.plant.angle_deg - q_held)) < 0.5


def test_recovery_from_unknown_posture_by_voice(cfg) -> None:
    rig = rig_in(cfg, "held_unlatched")
    start = rig.plant.angle_deg.copy()
    assert rig.ctl.handle_intent("stand").accepted
    first = rig.run(0.01)[0]
    assert np.max(np.abs(first.q_cmd_deg - start)) < 0.5  # starts where the joints are
    rig.run_until("stand", 10)
    assert np.max(np.abs(rig.plant.angle_deg)) < cfg.posture_tolerance_deg


def test_frozen_joint_times_out_to_held(cfg) -> None:
    rig = Rig(cfg)
    rig.plant.frozen[1] = True  # right knee stuck
    rig.ctl.handle_intent("stand")
    rig.run(cfg.sit_stand_duration_s + cfg.settle_timeout_s + 0.5)
    assert rig.ctl.state == "held" and rig.ctl.latched
    assert "did not reach" in rig.ctl.fault_reason or "follow" in rig.ctl.fault_reason


def test_tracking_error_faults(cfg) -> None:
    rig = Rig(cfg, np.zeros(6))
    rig.ctl.handle_intent("walk")
    rig.run(3.0)
    rig.plant.frozen[:] = True
    rig.run(3.0)
    assert rig.ctl.state == "held"


def test_controlled_stop_reaches_stand(cfg) -> None:
    rig = rig_in(cfg, "walk")
    assert rig.ctl.controlled_stop("voice silent").accepted
    assert rig.ctl.state == "completion"
    rig.run_until("stand", 6)
    assert not rig.ctl.controlled_stop("again").accepted


def test_invalid_measurements_fault_not_crash(cfg) -> None:
    ctl = MotionController(cfg, np.zeros(6))
    tick = ctl.step(np.array([np.nan, 0, 0, 0, 0, 0]), np.zeros(6))
    assert ctl.state == "held" and tick.hold and np.all(np.isfinite(tick.q_cmd_deg))
    ctl2 = MotionController(cfg, np.zeros(6))
    ctl2.step(np.zeros(3), np.zeros(3))
    assert ctl2.state == "held"


def test_paper_session_runs_all_states(cfg) -> None:
    rig = Rig(cfg)
    seen = []
    for intent, wait in (("stand", 3), ("walk", 6), ("speed_up", 4), ("slow_down", 4),
                         ("stop", 4), ("sit", 3)):
        assert rig.ctl.handle_intent(intent).accepted, intent
        seen += [t.state for t in rig.run(wait)]
    assert rig.ctl.state == "sit"
    assert set(seen) >= {"standing_up", "stand", "initiation", "walk", "completion",
                         "sitting_down", "sit"}
    assert rig.ctl.limiter.total_clamps == 0
