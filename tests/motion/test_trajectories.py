"""Trajectories: eqs. (5)-(7), stationary-point timing, and continuity of the blends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from appliance.motion.config import load_profile
from appliance.motion.joints import JOINT_TYPES
from appliance.motion.trajectories import (
    SitStandTrajectory,
    plan_sit_stand,
    series_slope,
    series_value,
    stationary_points,
)


@pytest.mark.parametrize("joint", JOINT_TYPES)
def test_sit_stand_starts_and_ends_at_rest_in_exactly_T(joint: str) -> None:
    prof = load_profile("paper_table2")
    series = prof.sit_stand[joint].series
    plan = plan_sit_stand(series, 2.0, None)
    # boundary conditions q'(t0) = q'(T) = 0
    for t in (0.0, 2.0):
        phase = plan.phase_sit_rad + plan.omega_s_rad_s * t
        assert abs(float(series_slope(series, phase))) < 1e-6
    # monotone in between: no other stationary point is crossed
    ts = np.linspace(0, 2.0, 401)
    q = np.array([plan.angle_deg(t) for t in ts])
    assert np.all(np.diff(q) <= 1e-9)  # H3 angle falls monotonically from sitting to 0
    assert q[-1] == pytest.approx(0.0, abs=1e-9)
    # without a sitting angle the result is the paper's eq. (7): -q_s + max(q_s)
    q_s = series_value(series, plan.phase_sit_rad + plan.omega_s_rad_s * ts)
    assert np.allclose(q, -q_s + q_s.max(), atol=1e-9)


def test_per_joint_frequencies_differ_and_are_signed() -> None:
    prof = load_profile("paper_table2")
    om = {jt: plan_sit_stand(prof.sit_stand[jt].series, 2.0, None).omega_s_rad_s
          for jt in JOINT_TYPES}
    assert len({round(v, 3) for v in om.values()}) == 3
    assert om["ankle"] < 0 < om["knee"]  # the ankle's series rises with falling phase


def test_paper_sit_stand_rows_are_not_h3_angles() -> None:
    """Why h3_default rescales: eq. (7) on the printed hip/ankle rows gives these postures."""
    prof = load_profile("paper_table2")
    sit = {jt: plan_sit_stand(prof.sit_stand[jt].series, 2.0, None).sit_angle_deg
           for jt in JOINT_TYPES}
    assert sit["hip"] == pytest.approx(12.4, abs=0.2)
    assert sit["knee"] == pytest.approx(90.5, abs=0.3)
    assert sit["ankle"] > 25  # beyond the H3's ankle range


def test_stationary_points_are_roots() -> None:
    s = load_profile("paper_table2").walk["knee"].series
    for p in stationary_points(s):
        assert abs(float(series_slope(s, p))) < 1e-8


def test_sit_stand_from_an_offset_start_is_continuous(cfg) -> None:
    ss = SitStandTrajectory(cfg.profile, cfg.sit_stand_duration_s)
    start = ss.sit_posture_deg + np.array([4.0, -3.0, 2.0, -5.0, 1.0, 0.0])
    q0 = ss.command(0.0, True, start)
    assert np.allclose(q0, start)
    assert np.allclose(ss.command(cfg.sit_stand_duration_s, True, start), 0.0)
    # starts at rest
    dq = (ss.command(0.01, True, start) - q0) / 0.01
    assert np.max(np.abs(dq)) < 2.0


def test_stand_walk_stop_continuous_in_position_and_velocity(cfg) -> None:
    from tests.motion.conftest import Rig

    rig = Rig(cfg, np.zeros(6))
    rig.run(1.0)
    assert rig.ctl.handle_intent("walk").accepted
    rig.run(12.0)
    assert rig.ctl.handle_intent("stop").accepted
    rig.run(5.0)
    q = np.array([t.q_des_deg for t in rig.ticks])
    dt = cfg.control_period_s
    # position: no step bigger than the walking pattern's own per-tick motion
    assert float(np.max(np.abs(np.diff(q, axis=0)))) < 2.0
    # velocity: at the blend boundaries (walk at 1 s, full walk at 3 s, stop at 13 s, stand
    # at 15 s) it changes per tick no more than in steady walking (a linear ramp would jump
    # by > 10 deg/s at once, see below)
    v = np.diff(q, axis=0) / dt
    dv = np.abs(np.diff(v, axis=0)).max(axis=1)
    steady = dv[int(4 / dt):int(12 / dt)].max()
    for t_boundary in (1.0, 3.0, 13.0, 15.0):
        i = int(t_boundary / dt)
        assert dv[i - 5:i + 5].max() <= steady, t_boundary
    assert steady < 10.0
    states = [t.state for t in rig.ticks]
    assert "initiation" in states and "walk" in states and states[-1] == "stand"
    assert rig.ctl.limiter.total_clamps == 0


def test_linear_ramp_would_jump_velocity(cfg) -> None:
    """The reason for the smooth ramp: eq. (4)'s t/T blend jumps the velocity by q_w/T."""
    from appliance.motion.trajectories import WalkingPattern

    walk = WalkingPattern(cfg.profile)
    theta0 = np.array([2.0, 2.0, 2.0, 2.0 + math.pi, 2.0 + math.pi, 2.0 + math.pi])
    q_w = walk.angles_deg(theta0, 1.0)
    jump_deg_s = np.abs(q_w) / cfg.cpg.ramp_period_s
    assert jump_deg_s.max() > 10.0  # deg/s at the very first tick of walking
