"""Central pattern generator: eqs. (1)-(4) of the paper, Table 1 as defaults.

One phase oscillator per joint (RH RK RA LH LK LA) with a common frequency omega(t) and
amplitude r(t); the Kuramoto coupling holds the joints of a leg in phase and the legs in
antiphase.

Coupling sign (a correction of the paper). Eq. (1) prints the coupling as
``+ v sin(theta_i - theta_j - phi_ij)``. For a pair, the offset error psi = theta_i - theta_j
- phi_ij then obeys d(psi)/dt = +2 v sin(psi): psi = 0 is a *repeller*, so the printed sign
would push the legs out of antiphase, the opposite of what the text claims ("returns the
joints to their original trajectories if the phases are perturbed"). We use the standard
Kuramoto sign, ``- v sin(theta_i - theta_j - phi_ij)``, for which d(psi)/dt = -2 v sin(psi) and
the offset is an attractor. With all-to-all coupling of N = 6 oscillators a perturbation of
the offsets decays at rate N v = 0.6 /s (time constant ~1.7 s).

Integration: classical fixed-step RK4 at the control period (10 ms), with the ramp lambda
evaluated at the stage times. The stiffest part is the critically damped omega/r dynamics
(poles at -beta/2 = -15.7 /s, h*|pole| = 0.16, well inside RK4's stability region); the global
error against RK4 at 10 kHz over 10 s (a speed change and a 0.7 rad kick) is 6e-13 rad in phase
(tests/motion/test_cpg.py asserts < 1e-6).
Ramp in the speed dynamics (a correction of eqs. 2-3). The paper multiplies the accelerations
by lambda: ``omega'' = lambda beta (beta/4 (Omega - omega) - omega')``. That is critically
damped only at lambda = 1; its damping ratio is sqrt(lambda), so a speed command during the
ramp (lambda < 1) overshoots (at lambda = 0.05, two "speed up"s drove omega to 2.31 rad/s,
past the 2.1 rad/s limit), and a velocity left when lambda reaches 0 keeps omega drifting.
We read lambda as a rate of time instead: with s the ramp-scaled time (ds/dt = lambda),
``d omega/dt = lambda u`` and ``du/dt = lambda beta (beta/4 (Omega - omega) - u)``. In s this
is the paper's critically damped system for every lambda, so it never overshoots a target set
from rest or beyond the target it was heading for; at lambda = 1 it is the paper's equation;
at lambda = 0 it is frozen. As a last guarantee, ``step`` clamps omega and r to the safe range
(stopping their motion there), so no ramp shape can carry the gait outside it.
Speed updates, eqs. (2)-(3): Omega_n = Omega_{n-1} +/- c_theta and A_n = A_{n-1} +/- c_r, kept
as equations but with safe constants and a safe range: a command that would leave
[omega_min, omega_max] x [amplitude_min, amplitude_max] is refused with a reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from appliance.motion.config import CpgConfig
from appliance.motion.joints import LEG_OF_JOINT

_EPS = 1e-9


@dataclass(frozen=True)
class SpeedChange:
    accepted: bool
    reason: str
    omega_target_rad_s: float
    amplitude_target: float


class Cpg:
    """State: phases theta (6), omega, d omega/ds, r, dr/ds, and the targets Omega_n, A_n.

    ``omega_dot`` and ``r_dot`` are rates in the ramp-scaled time s (ds/dt = lambda); the rate
    in real time is lambda times them.
    """

    def __init__(self, config: CpgConfig) -> None:
        self.config = config
        # per-oscillator offsets p_i so that phi_ij = p_i - p_j: right leg 0, left leg phi_lr
        self._p = [config.phase_offset_between_legs_rad * leg for leg in LEG_OF_JOINT]
        self.reset()

    def reset(self) -> None:
        """Initial conditions of Table 1: the start of every new walk."""
        c = self.config
        self.theta = [c.theta_right0_rad if leg == 0 else c.theta_left0_rad
                      for leg in LEG_OF_JOINT]
        self.omega = c.omega0_rad_s
        self.omega_dot = 0.0
        self.r = c.amplitude0
        self.r_dot = 0.0
        self.omega_target = c.omega0_rad_s
        self.amplitude_target = c.amplitude0

    # -- eqs. (2)-(3) ---------------------------------------------------------------------
    def propose_speed(self, intent: str) -> SpeedChange:
        """What ``speed_up``/``slow_down`` would do, refused if it leaves the safe range."""
        c = self.config
        sign = {"speed_up": 1.0, "slow_down": -1.0}.get(intent)
        if sign is None:
            return SpeedChange(False, f"{intent!r} is not a speed command",
                               self.omega_target, self.amplitude_target)
        om = self.omega_target + sign * c.c_theta_rad_s
        amp = self.amplitude_target + sign * c.c_r
        if om > c.omega_max_rad_s + _EPS or amp > c.amplitude_max + _EPS:
            return SpeedChange(False, "already at the fastest safe speed "
                               f"(frequency {self.omega_target:.2f} rad/s, "
                               f"limit {c.omega_max_rad_s:.2f})", om, amp)
        if om < c.omega_min_rad_s - _EPS or amp < c.amplitude_min - _EPS:
            return SpeedChange(False, "already at the slowest safe speed "
                               f"(frequency {self.omega_target:.2f} rad/s, "
                               f"limit {c.omega_min_rad_s:.2f})", om, amp)
        return SpeedChange(True, "", om, amp)

    def apply_speed(self, change: SpeedChange) -> None:
        if change.accepted:
            self.omega_target = change.omega_target_rad_s
            self.amplitude_target = change.amplitude_target

    # -- eq. (1) --------------------------------------------------------------------------
    def _derivatives(self, theta: list[float], om: float, om_d: float, r: float, r_d: float,
                     lam: float) -> tuple[list[float], float, float, float, float]:
        c = self.config
        # all-to-all coupling with uniform strength v, in O(N) through the order parameter:
        # sum_j sin(psi_i - psi_j) = sin(psi_i) sum cos(psi_j) - cos(psi_i) sum sin(psi_j)
        # (one pass, plain zip: this runs four times per tick; same arithmetic as before)
        sin, cos = math.sin, math.cos
        s: list[float] = []
        co: list[float] = []
        for t, p in zip(theta, self._p):  # noqa: B905 - both are always N_JOINTS long
            x = t - p
            s.append(sin(x))
            co.append(cos(x))
        vc, vs = c.coupling * sum(co), c.coupling * sum(s)
        d_theta = [om - (si * vc - ci * vs) for si, ci in zip(s, co)]  # noqa: B905
        bw, br = c.beta_omega, c.beta_r
        om_dd = lam * bw * (bw / 4.0 * (self.omega_target - om) - om_d)
        r_dd = lam * br * (br / 4.0 * (self.amplitude_target - r) - r_d)
        return d_theta, lam * om_d, om_dd, lam * r_d, r_dd

    def step(self, dt_s: float, lam0: float, lam_mid: float, lam1: float) -> None:
        """One RK4 step; ``lam*`` is the ramp at the start, middle and end of the step."""
        th, om, omd, r, rd = self.theta, self.omega, self.omega_dot, self.r, self.r_dot
        h = dt_s
        h2 = h / 2
        k1 = self._derivatives(th, om, omd, r, rd, lam0)
        k2 = self._derivatives([t + h2 * d for t, d in zip(th, k1[0], strict=True)],
                               om + h2 * k1[1], omd + h2 * k1[2],
                               r + h2 * k1[3], rd + h2 * k1[4], lam_mid)
        k3 = self._derivatives([t + h2 * d for t, d in zip(th, k2[0], strict=True)],
                               om + h2 * k2[1], omd + h2 * k2[2],
                               r + h2 * k2[3], rd + h2 * k2[4], lam_mid)
        k4 = self._derivatives([t + h * d for t, d in zip(th, k3[0], strict=True)],
                               om + h * k3[1], omd + h * k3[2],
                               r + h * k3[3], rd + h * k3[4], lam1)
        w = h / 6.0
        self.theta = [t + w * (a + 2 * b + 2 * c + d) for t, a, b, c, d
                      in zip(th, k1[0], k2[0], k3[0], k4[0], strict=True)]
        self.omega = om + w * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self.omega_dot = omd + w * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        self.r = r + w * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
        self.r_dot = rd + w * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4])
        self._clamp_to_safe_range()
        # keep phases bounded for long runs without changing sin/cos of them
        if abs(self.theta[0]) > 1e4:
            shift = 2 * math.pi * math.floor(self.theta[0] / (2 * math.pi))
            self.theta = [t - shift for t in self.theta]

    def _clamp_to_safe_range(self) -> None:
        """Hold omega and r inside the range ``propose_speed`` enforces on the targets.

        The dynamics above do not leave it in exact arithmetic; this keeps rounding and any
        future ramp shape from doing so, and stops the motion at the bound instead of letting it
        press on.
        """
        c = self.config
        if self.omega > c.omega_max_rad_s or self.omega < c.omega_min_rad_s:
            self.omega = min(max(self.omega, c.omega_min_rad_s), c.omega_max_rad_s)
            self.omega_dot = 0.0
        if self.r > c.amplitude_max or self.r < c.amplitude_min:
            self.r = min(max(self.r, c.amplitude_min), c.amplitude_max)
            self.r_dot = 0.0

    def theta_array(self) -> np.ndarray:
        return np.array(self.theta)

    def left_right_offset_error_rad(self) -> float:
        """Deviation of (theta_LH - theta_RH) from the commanded offset, wrapped to (-pi, pi]."""
        d = self.theta[3] - self.theta[0] - self.config.phase_offset_between_legs_rad
        return math.atan2(math.sin(d), math.cos(d))


def smooth_ramp(s: float) -> float:
    """C1 ramp 3s^2 - 2s^3 on [0, 1] (a correction of eq. 4's linear t/T).

    The paper's linear ramp has a non-zero slope at both ends, so blending the walking pattern
    in with it (q = lambda q_w) jumps the joint velocity by q_w/T at the start and at the end
    of the ramp. The smooth ramp has zero slope at both ends, which makes stand -> walk and
    walk -> stop continuous in position and velocity, as the text intends.
    """
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)
