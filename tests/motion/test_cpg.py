"""CPG: the coupling sign, phase-locking, integration error and the speed updates."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from appliance.motion.cpg import Cpg, smooth_ramp


def wrap(x: float) -> float:
    return math.atan2(math.sin(x), math.cos(x))


def offsets(cpg: Cpg) -> list[float]:
    """Every joint's deviation from its commanded offset relative to the right hip."""
    p = cpg._p
    return [wrap(cpg.theta[i] - cpg.theta[0] - (p[i] - p[0])) for i in range(6)]


def test_paper_sign_repels_the_antiphase() -> None:
    """Eq. (1) as printed: two oscillators started near antiphase drift away from it."""
    v, phi, om, h = 0.1, math.pi, 1.0, 0.01
    th_r, th_l = 0.0, math.pi + 0.1
    for _ in range(6000):  # 60 s
        d_r = om + v * math.sin(th_r - th_l - (-phi))
        d_l = om + v * math.sin(th_l - th_r - phi)
        th_r, th_l = th_r + h * d_r, th_l + h * d_l
    assert abs(wrap(th_l - th_r - phi)) > 3.0  # ended near in-phase: the legs would collide


def test_perturbed_phase_returns(cfg) -> None:
    cpg = Cpg(cfg.cpg)
    cpg.theta[3] += 1.0  # left hip pushed 1 rad off
    assert abs(cpg.left_right_offset_error_rad()) == pytest.approx(1.0)
    history = []
    for _ in range(int(20 / 0.01)):
        cpg.step(0.01, 1.0, 1.0, 1.0)
        history.append(abs(cpg.left_right_offset_error_rad()))
    assert history[int(5 / 0.01)] < 0.25  # time constant ~1/(N v) = 1.7 s
    assert history[-1] < 1e-3
    assert max(abs(o) for o in offsets(cpg)) < 1e-3
    assert np.all(np.diff(history) <= 1e-12)  # monotone return, no oscillation


def test_ten_minute_walk_keeps_antiphase(cfg) -> None:
    cpg = Cpg(cfg.cpg)
    worst = 0.0
    for _ in range(int(600 / 0.01)):
        cpg.step(0.01, 1.0, 1.0, 1.0)
        worst = max(worst, max(abs(o) for o in offsets(cpg)))
    assert worst < 1e-9
    # and the phase advanced by omega * t: nothing slowed down or drifted
    assert cpg.omega == pytest.approx(cfg.cpg.omega0_rad_s)


def test_rk4_error_against_fine_reference(cfg) -> None:
    """RK4 at 100 Hz vs RK4 at 10 kHz over a speed change and a perturbation."""
    def run(h: float) -> Cpg:
        cpg = Cpg(cfg.cpg)
        cpg.theta[4] += 0.7
        cpg.apply_speed(cpg.propose_speed("speed_up"))
        for _ in range(round(10 / h)):
            cpg.step(h, 1.0, 1.0, 1.0)
        return cpg

    coarse, fine = run(0.01), run(0.0001)
    err = max(abs(a - b) for a, b in zip(coarse.theta, fine.theta, strict=True))
    assert err < 1e-6
    assert abs(coarse.omega - fine.omega) < 1e-8


def test_frequency_and_amplitude_critically_damped(cfg) -> None:
    cpg = Cpg(cfg.cpg)
    change = cpg.propose_speed("speed_up")
    assert change.accepted
    cpg.apply_speed(change)
    om = []
    for _ in range(300):
        cpg.step(0.01, 1.0, 1.0, 1.0)
        om.append(cpg.omega)
    target = cfg.cpg.omega0_rad_s + cfg.cpg.c_theta_rad_s
    assert max(om) <= target + 1e-9  # no overshoot
    assert om[-1] == pytest.approx(target, abs=1e-6)
    assert cpg.r == pytest.approx(cfg.cpg.amplitude0 + cfg.cpg.c_r, abs=1e-6)


def test_lambda_zero_freezes_speed_dynamics(cfg) -> None:
    cpg = Cpg(cfg.cpg)
    cpg.apply_speed(cpg.propose_speed("speed_up"))
    for _ in range(100):
        cpg.step(0.01, 0.0, 0.0, 0.0)
    assert cpg.omega == cfg.cpg.omega0_rad_s


def test_speed_range_refusals(cfg) -> None:
    cpg = Cpg(cfg.cpg)
    ups = 0
    while (c := cpg.propose_speed("speed_up")).accepted:
        cpg.apply_speed(c)
        ups += 1
    assert ups == 2
    assert "fastest" in c.reason
    assert cpg.omega_target <= cfg.cpg.omega_max_rad_s
    cpg.reset()
    downs = 0
    while (c := cpg.propose_speed("slow_down")).accepted:
        cpg.apply_speed(c)
        downs += 1
    assert downs == 2 and "slowest" in c.reason
    assert cpg.omega_target > 0


def test_paper_constants_would_be_unsafe(cfg) -> None:
    """With c_theta = 2, c_r = 2.5 one command leaves the safe range, so it is refused."""
    paper = dataclasses.replace(cfg.cpg, c_theta_rad_s=2.0, c_r=2.5)
    cpg = Cpg(paper)
    assert not cpg.propose_speed("speed_up").accepted  # would be r = 3.5
    slow = cpg.propose_speed("slow_down")
    assert not slow.accepted and slow.omega_target_rad_s < 0  # would be negative frequency


def test_smooth_ramp_has_flat_ends() -> None:
    h = 1e-6
    assert smooth_ramp(0.0) == 0.0 and smooth_ramp(1.0) == 1.0
    assert (smooth_ramp(h) - smooth_ramp(0.0)) / h < 1e-5
    assert (smooth_ramp(1.0) - smooth_ramp(1.0 - h)) / h < 1e-5
    xs = np.linspace(0, 1, 101)
    assert np.all(np.diff([smooth_ramp(x) for x in xs]) >= 0)


@pytest.mark.parametrize("lam", [1.0, 0.5, 0.2, 0.05])
def test_speed_change_during_the_ramp_never_overshoots(cfg, lam) -> None:
    # the paper's form is damped by sqrt(lambda): at lambda 0.05 two "speed up"s drove omega
    # to 2.31 rad/s (limit 2.1) and r to 1.149 (limit 1.1)
    cpg = Cpg(cfg.cpg)
    for _ in range(2):
        cpg.apply_speed(cpg.propose_speed("speed_up"))
    top_omega = cfg.cpg.omega0_rad_s + 2 * cfg.cpg.c_theta_rad_s
    top_r = cfg.cpg.amplitude0 + 2 * cfg.cpg.c_r
    om, r = [], []
    for _ in range(int(3.0 / lam / 0.01)):
        cpg.step(0.01, lam, lam, lam)
        om.append(cpg.omega)
        r.append(cpg.r)
    assert max(om) <= top_omega + 1e-12 and max(r) <= top_r + 1e-12
    assert om[-1] == pytest.approx(top_omega, abs=1e-3)


def test_speed_dynamics_stop_when_the_ramp_reaches_zero(cfg) -> None:
    # a speed change just before the end of the ramp leaves a rate; with the paper's form it
    # kept omega drifting while lambda = 0
    cpg = Cpg(cfg.cpg)
    cpg.apply_speed(cpg.propose_speed("speed_up"))
    for k in range(50):
        lam0, lam1 = 1.0 - smooth_ramp(k / 50), 1.0 - smooth_ramp((k + 1) / 50)
        cpg.step(0.01, lam0, 1.0 - smooth_ramp((k + 0.5) / 50), lam1)
    frozen = cpg.omega
    for _ in range(200):
        cpg.step(0.01, 0.0, 0.0, 0.0)
    assert cpg.omega == frozen
    assert cfg.cpg.omega0_rad_s < frozen < cfg.cpg.omega0_rad_s + cfg.cpg.c_theta_rad_s


def test_state_outside_the_safe_range_is_clamped_and_stopped(cfg) -> None:
    cpg = Cpg(cfg.cpg)
    cpg.omega, cpg.omega_dot = cfg.cpg.omega_max_rad_s + 0.3, 5.0
    cpg.r, cpg.r_dot = cfg.cpg.amplitude_min - 0.2, -5.0
    cpg.step(0.01, 1.0, 1.0, 1.0)
    assert cpg.omega == cfg.cpg.omega_max_rad_s and cpg.omega_dot == 0.0
    assert cpg.r == cfg.cpg.amplitude_min and cpg.r_dot == 0.0
