"""Review findings for appliance/motion: each test fails on the code it was written against.

Each test states the expected safe behaviour; the docstring says what currently happens.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from appliance.motion.config import REPO_CONFIG_DIR, MotionConfig, load_motion_config
from appliance.motion.controller import MotionController
from appliance.motion.plant import PlantModel
from appliance.motion.simulate import parse_script, simulate
from appliance.settings import ConfigError

ZERO = np.zeros(6)


def _rig_run(ctl: MotionController, plant: PlantModel, ticks: int) -> list:
    out = []
    for _ in range(ticks):
        tick = ctl.step(plant.angle_deg, plant.velocity_deg_s)
        plant.step(tick.q_cmd_deg, ctl.dt_s)
        out.append(tick)
    return out


def _config_variant(tmp_path: Path, **values: object) -> Path:
    """The shipped config with some keys replaced (first occurrence of each key)."""
    text = (REPO_CONFIG_DIR / "exovoice.toml").read_text()
    for key, value in values.items():
        text, n = re.subn(rf"(?m)^{key}\s*=\s*[^#\n]*", f"{key} = {value}", text, count=1)
        assert n == 1, key
    path = tmp_path / "exovoice.toml"
    path.write_text(text)
    shutil.copytree(REPO_CONFIG_DIR / "profiles", tmp_path / "profiles")
    return path


# -- leaving held: the first position-control command must start at the measured angles ----

def test_nan_startup_measurement_never_gives_nan_setpoint_in_position_control(
        cfg: MotionConfig) -> None:
    """A NaN in the first measurement leaves limiter.previous_deg NaN (limits.py:445, np.clip
    keeps NaN) and _hold_deg NaN; the held state is not latched (controller.py:95-101), so
    'stand' is accepted and q_cmd stays NaN on that joint with hold=False."""
    ctl = MotionController(cfg, np.array([np.nan, 0, 0, 0, 0, 0]))
    ctl.step(ZERO, ZERO)
    ctl.handle_intent("stand")
    for _ in range(5):
        tick = ctl.step(ZERO, ZERO)
        if not tick.hold:
            assert np.all(np.isfinite(tick.q_cmd_deg)), tick.q_cmd_deg


def test_inf_startup_measurement_then_stand_starts_where_the_joints_are(
        cfg: MotionConfig) -> None:
    """An inf first reading is clipped into limiter.previous_deg as 100/100/25 deg; when the
    joints then read 0 and 'stand' is accepted from (unlatched) held, the motion is anchored
    on that stale command (controller.py:189), so the first position command is ~100 deg
    from the measured angles."""
    ctl = MotionController(cfg, np.full(6, np.inf))
    ctl.step(ZERO, ZERO)
    ctl.handle_intent("stand")
    tick = ctl.step(ZERO, ZERO)
    assert tick.hold or np.max(np.abs(tick.q_cmd_deg - ZERO)) <= 2.0, tick.q_cmd_deg


def test_recovery_from_unknown_posture_starts_from_the_current_measured_angles(
        cfg: MotionConfig) -> None:
    """In held the joints may move (the wearer, a therapist, sag under type 5). 'stand' from
    an unknown posture anchors on the last held command, not on the current measurement
    (controller.py:189, limiter never rebased on this path), so the first position command
    is 10 deg away from where the joints are."""
    q0 = np.array([40.0, 40.0, 0.0, 40.0, 40.0, 0.0])
    ctl = MotionController(cfg, q0)
    assert ctl.state == "held"
    meas = q0.copy()
    for k in range(100):
        meas[0] = 40.0 + 0.1 * (k + 1)
        ctl.step(meas, ZERO)
    assert ctl.handle_intent("stand").accepted
    tick = ctl.step(meas, ZERO)
    assert np.max(np.abs(tick.q_cmd_deg - meas)) <= 2.0, (tick.q_cmd_deg, meas)


def test_reset_never_moves_the_joints_even_if_they_moved_while_held(
        cfg: MotionConfig) -> None:
    """reset() sets _hold_deg = measured (controller.py:162), but the state change it triggers
    overwrites it with _last_cmd (controller.py:197-198), the command held since the fault.
    Fault mid-stride, joints brought back to standing, reset: the controller then drives the
    joints back towards the mid-stride posture at the full rate limit."""
    ctl = MotionController(cfg, ZERO)
    plant = PlantModel(cfg.plant, ctl.limiter.previous_deg)
    ctl.handle_intent("walk")
    _rig_run(ctl, plant, 500)
    ctl.fault("test fault mid-stride")
    for _ in range(100):  # joints brought to standing while held
        ctl.step(ZERO, ZERO)
    result = ctl.reset()
    assert result.accepted and ctl.state == "stand"
    worst = 0.0
    for _ in range(50):
        tick = ctl.step(ZERO, ZERO)
        if not tick.hold:
            worst = max(worst, float(np.max(np.abs(tick.q_cmd_deg - ZERO))))
    assert worst <= 0.5, f"reset moved a joint by {worst:.1f} deg"


# -- stop during locomotion initiation ---------------------------------------------------

def test_stop_during_initiation_from_an_offset_standing_posture_does_not_jump(
        cfg: MotionConfig) -> None:
    """Initiation blends from the anchor (the held standing angles), completion from the
    nominal stand posture 0 (controller.py:233): stopping at lambda ~0.2 from a standing
    posture 6 deg off (inside infer_tolerance) jumps q_des by (1-lambda)*6 = 4.7 deg in one
    tick and needs the rate limiter."""
    q0 = np.array([6.0, 0, 0, 6.0, 0, 0])
    ctl = MotionController(cfg, q0)
    plant = PlantModel(cfg.plant, ctl.limiter.previous_deg)
    assert ctl.state == "stand"
    assert ctl.handle_intent("walk").accepted
    before = _rig_run(ctl, plant, 60)
    assert ctl.handle_intent("stop").accepted
    after = _rig_run(ctl, plant, 5)
    q = np.array([t.q_des_deg for t in before + after])
    jump = float(np.max(np.abs(np.diff(q, axis=0))))
    assert jump <= 1.0, f"q_des jumps {jump:.2f} deg in one tick at stop"
    assert ctl.limiter.rate_clamps.sum() == 0


def test_stop_during_initiation_keeps_the_velocity_continuous(cfg: MotionConfig) -> None:
    """Completion restarts lambda with zero slope (controller.py:226) while initiation's lambda
    is rising at up to 1.5/T: the joint velocity jumps by lambda'*q_w (~40 deg/s at the hip)
    in one tick, although walk-to-stop must be continuous in velocity."""
    ctl = MotionController(cfg, ZERO)
    plant = PlantModel(cfg.plant, ctl.limiter.previous_deg)
    ctl.handle_intent("walk")
    before = _rig_run(ctl, plant, 100)  # lambda' is largest at T/2 = 1 s
    ctl.handle_intent("stop")
    after = _rig_run(ctl, plant, 5)
    q = np.array([t.q_des_deg for t in before + after])
    accel = np.abs(np.diff(q, n=2, axis=0)) / cfg.control_period_s ** 2
    normal = float(accel[5:95].max())
    at_stop = float(accel[95:].max())
    assert at_stop <= 1000.0, (f"{at_stop:.0f} deg/s^2 at the stop tick "
                               f"(initiation itself peaks at {normal:.0f} deg/s^2)")


# -- recovery motions from an unknown posture ---------------------------------------------

@pytest.mark.parametrize(("start", "intent"), [
    ((0.0, 60.0, -20.0, 0.0, 60.0, -20.0), "sit"),
    ((40.0, 40.0, 0.0, 40.0, 40.0, 0.0), "stand"),
])
def test_recovery_motion_stays_between_start_and_target(
        cfg: MotionConfig, start: tuple[float, ...], intent: str) -> None:
    """SitStandTrajectory.command (trajectories.py:291-294) adds fade*(start - nominal_start)
    to the nominal motion, which is not a convex blend: sitting down from (0, 60, -20) asks
    the knee for 100.6 deg (over the 100 deg limit, clamped 36 times); standing up from
    (40, 40, 0) first flexes the knee further, to 47.9 deg, and the hip to -1 deg."""
    q0 = np.array(start)
    ctl = MotionController(cfg, q0)
    plant = PlantModel(cfg.plant, ctl.limiter.previous_deg)
    assert ctl.handle_intent(intent).accepted
    ticks = _rig_run(ctl, plant, 500)
    q = np.array([t.q_des_deg for t in ticks])
    target = ctl.sit_posture_deg if intent == "sit" else ctl.stand_posture_deg
    lo = np.minimum(q0, target) - 0.5
    hi = np.maximum(q0, target) + 0.5
    assert ctl.limiter.total_clamps == 0, ctl.limiter.report()
    assert np.all(q >= lo) and np.all(q <= hi), (q.min(axis=0), q.max(axis=0))


# -- config values that pass validation but are unsafe -------------------------------------

def test_config_refuses_legs_in_phase(tmp_path: Path) -> None:
    """phase_offset_between_legs_rad accepts anything in [-2pi, 2pi] (config.py:171-173):
    0 walks both legs in phase (both knees flex together), and loads without complaint."""
    path = _config_variant(tmp_path, phase_offset_between_legs_rad=0.0, theta_left0_rad=2.0)
    with pytest.raises(ConfigError):
        load_motion_config(path)


def test_config_refuses_initial_phases_that_contradict_the_leg_offset(tmp_path: Path) -> None:
    """theta_left0_rad is validated on its own (config.py:178): theta_l(0) = theta_r(0) with
    phi_lr = pi starts on the coupling's unstable equilibrium, and the legs walk in phase for
    the whole simulated walk."""
    path = _config_variant(tmp_path, theta_left0_rad=2.0)
    try:
        cfg = load_motion_config(path)
    except ConfigError:
        return  # refused: fine
    res = simulate(cfg, parse_script("0:stand 5:walk"), 12.0)
    walking = np.array([s == "walk" for s in res.state])
    d = res.theta[walking, 3] - res.theta[walking, 0] - cfg.cpg.phase_offset_between_legs_rad
    err = np.abs(np.arctan2(np.sin(d), np.cos(d)))
    assert err[-1] < 0.5, f"left-right offset off by {err[-1]:.2f} rad after 5 s of walking"


def test_config_with_a_small_step_limit_is_refused_or_never_clamps(tmp_path: Path) -> None:
    """check_profile (trajectories.py:339) checks velocities against max_velocity_deg_s only,
    not against max_step_deg / control_period_s, which the limiter also enforces
    (limits.py:444). max_step_deg = 0.5 (50 deg/s) loads, and a normal session is then
    rate-clamped thousands of times (the same happens with control_period_s = 0.02)."""
    path = _config_variant(tmp_path, max_step_deg=0.5)
    try:
        cfg = load_motion_config(path)
    except ConfigError:
        return
    res = simulate(cfg, parse_script("0:stand 5:walk 12:stop 18:sit"), 22.0)
    assert res.limiter_report["total"] == 0, res.limiter_report


# -- untrusted measurements ----------------------------------------------------------------

@pytest.mark.parametrize("measured", [
    ["a"] * 6,
    [0, 0, 0, 0, 0, [1]],
    {"rh": 0.0},
], ids=["strings", "ragged", "dict"])
def test_step_never_raises_on_garbage_measurements(cfg: MotionConfig, measured: object) -> None:
    """controller.py:205 np.asarray(..., dtype=float) raises ValueError/TypeError before the
    validity check; an invalid measurement must fault to held instead."""
    ctl = MotionController(cfg, ZERO)
    tick = ctl.step(measured, ZERO)  # type: ignore[arg-type]
    assert tick.hold and ctl.state == "held"


@pytest.mark.parametrize("measured", [
    [1e308, -1e308, 0.0, 0.0, 0.0, 0.0],
    [500.0] * 6,
], ids=["cancelling-huge", "far-outside-mechanical-range"])
def test_implausible_measurement_faults_at_once(cfg: MotionConfig, measured: list) -> None:
    """The validity check is math.isfinite(q.sum() + v.sum()) (controller.py:208): huge values
    that cancel pass, and there is no plausibility range at all, so 500 deg is taken as a
    valid joint angle (only the tracking check reacts, 0.5 s later)."""
    ctl = MotionController(cfg, ZERO)
    ctl.step(np.array(measured), ZERO)
    assert ctl.state == "held"


# -- API hygiene -------------------------------------------------------------------------------

def test_tick_command_does_not_alias_the_limiter_state(cfg: MotionConfig) -> None:
    """limits.py:477-479 returns the same array it keeps as previous_deg, and Tick carries it
    as q_cmd_deg: a consumer that edits the tick's array in place (clamping, rounding for the
    wire) silently moves the limiter's reference, so the next step is no longer limited
    relative to the command that was returned."""
    ctl = MotionController(cfg, ZERO)
    tick = ctl.step(ZERO, ZERO)
    returned = tick.q_cmd_deg.copy()
    tick.q_cmd_deg[:] += 50.0  # a consumer's in-place edit
    nxt = ctl.step(ZERO, ZERO)
    assert np.max(np.abs(nxt.q_cmd_deg - returned)) <= 2.0, nxt.q_cmd_deg
