"""Joint trajectories: walking (eq. 5) and sit-to-stand / stand-to-sit (eqs. 6-7).

Walking, eq. (5): ``q_w_i = r(t) * F_i(theta_i(t))`` with F_i the joint's Table 2 walking
series; the profile may scale (``gain``) and shift (``offset_deg``) a joint to fit the H3.

Sit-to-stand, eq. (6): ``q_s_i(t) = F_i(omega_s_i t + phase_i)``. The paper asks for
``dq/dt = 0`` at the start and at the end of the movement, which a Fourier series only gives
at its stationary points; so for each joint we find the two consecutive stationary points
with the largest excursion (sitting = the lower value of q_s, standing = the higher, because
eq. (7) negates) and choose ``omega_s_i`` = (phase distance between them) / T, with the sign
that runs from sitting to standing without passing another stationary point. The movement is
then monotone, starts and ends at rest, and takes exactly T. Eq. (7), ``-q_s + max q_s``, maps
standing to 0 deg; we normalise by the series' range and multiply by the profile's sitting
angle, which is exactly eq. (7) when the profile gives none. Stand-to-sit is the time reverse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from appliance.motion.config import FourierSeries, MotionConfig, TrajectoryProfile
from appliance.motion.joints import JOINT_TYPES, N_JOINTS, TYPE_OF_JOINT


def series_value(series: FourierSeries, x: float | np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    out = np.full(x.shape, series.a[0])
    for k in range(1, len(series.a)):
        out = out + series.a[k] * np.cos(k * x) + series.b[k - 1] * np.sin(k * x)
    return out


def series_slope(series: FourierSeries, x: float | np.ndarray) -> np.ndarray:
    """d/dx of the series, degrees per radian."""
    x = np.asarray(x, dtype=float)
    out = np.zeros(x.shape)
    for k in range(1, len(series.a)):
        out = out - k * series.a[k] * np.sin(k * x) + k * series.b[k - 1] * np.cos(k * x)
    return out


def stationary_points(series: FourierSeries, grid: int = 7200) -> list[float]:
    """Phases in [0, 2 pi) where the slope is zero, found by sign change and bisection."""
    x = np.linspace(0.0, 2 * math.pi, grid + 1)
    d = series_slope(series, x)
    roots: list[float] = []
    for i in range(grid):
        if d[i] == 0.0:
            roots.append(float(x[i]))
        elif d[i] * d[i + 1] < 0.0:
            lo, hi = float(x[i]), float(x[i + 1])
            dlo = float(d[i])
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                dm = float(series_slope(series, mid))
                if dm * dlo > 0:
                    lo, dlo = mid, dm
                else:
                    hi = mid
            roots.append(0.5 * (lo + hi))
    return roots


@dataclass(frozen=True)
class SitStandJointPlan:
    """Sit-to-stand of one joint: phase runs from ``phase_sit`` by ``omega_s * t``."""

    series: FourierSeries
    phase_sit_rad: float
    omega_s_rad_s: float
    value_sit: float  # q_s at sitting (lower)
    value_stand: float  # q_s at standing (higher)
    sit_angle_deg: float  # H3 angle when seated (standing is 0)

    def fraction_to_stand(self, t_s: float) -> float:
        """0 when seated, 1 when standing, monotone in between (eq. 6 normalised)."""
        phase = self.phase_sit_rad + self.omega_s_rad_s * t_s
        q_s = float(series_value(self.series, phase))
        return (q_s - self.value_sit) / (self.value_stand - self.value_sit)

    def angle_deg(self, t_s: float) -> float:
        """H3 angle ``t_s`` seconds into the sit-to-stand motion (eq. 7, rescaled)."""
        return self.sit_angle_deg * (1.0 - self.fraction_to_stand(t_s))


def plan_sit_stand(series: FourierSeries, duration_s: float,
                   sit_angle_deg: float | None) -> SitStandJointPlan:
    pts = stationary_points(series)
    if len(pts) < 2:
        raise ValueError("series has fewer than two stationary points")
    vals = [float(series_value(series, p)) for p in pts]
    best = None
    n = len(pts)
    for i in range(n):  # consecutive pairs, cyclically
        j = (i + 1) % n
        span = (pts[j] - pts[i]) % (2 * math.pi)
        excursion = abs(vals[j] - vals[i])
        if best is None or excursion > best[0]:
            best = (excursion, i, j, span)
    assert best is not None
    _, i, j, span = best
    if vals[i] < vals[j]:  # sitting at i, rising with increasing phase to j
        phase_sit, omega_s, v_sit, v_stand = pts[i], span / duration_s, vals[i], vals[j]
    else:  # sitting at j, phase runs backwards to i
        phase_sit, omega_s, v_sit, v_stand = pts[j], -span / duration_s, vals[j], vals[i]
    sit_angle = v_stand - v_sit if sit_angle_deg is None else sit_angle_deg
    return SitStandJointPlan(series, phase_sit, omega_s, v_sit, v_stand, sit_angle)


class SitStandTrajectory:
    """Six-joint sit-to-stand / stand-to-sit over ``duration_s`` from a measured start.

    Each joint follows ``start + p(t) (target - start)``, where p is that joint's normalised
    nominal progress (0 -> 1, monotone, at rest at both ends, from eqs. 6-7). From the nominal
    sitting or standing posture this is exactly the nominal motion; from anywhere else (a
    restart, recovery after a fault) the command starts where the joints are, never leaves
    the interval between start and target, and still ends on the target at rest.
    """

    def __init__(self, profile: TrajectoryProfile, duration_s: float) -> None:
        self.duration_s = duration_s
        self.plans = {jt: plan_sit_stand(profile.sit_stand[jt].series, duration_s,
                                         profile.sit_stand[jt].sit_angle_deg)
                      for jt in JOINT_TYPES}
        self.sit_posture_deg = np.array([self.plans[t].sit_angle_deg for t in TYPE_OF_JOINT])
        self.stand_posture_deg = np.zeros(N_JOINTS)

    def progress(self, t_s: float, standing_up: bool) -> np.ndarray:
        """Per joint, the fraction of the way from the start posture to the target."""
        t = min(max(t_s, 0.0), self.duration_s)
        per_type = {}
        for jt, plan in self.plans.items():
            if standing_up:
                per_type[jt] = plan.fraction_to_stand(t)
            else:  # the time reverse: progress towards sitting
                per_type[jt] = 1.0 - plan.fraction_to_stand(self.duration_s - t)
        return np.clip(np.array([per_type[t_] for t_ in TYPE_OF_JOINT]), 0.0, 1.0)

    def nominal(self, t_s: float, standing_up: bool) -> np.ndarray:
        start = self.sit_posture_deg if standing_up else self.stand_posture_deg
        return self.command(t_s, standing_up, start)

    def command(self, t_s: float, standing_up: bool, start_deg: np.ndarray) -> np.ndarray:
        target = self.stand_posture_deg if standing_up else self.sit_posture_deg
        return start_deg + self.progress(t_s, standing_up) * (target - start_deg)


class WalkingPattern:
    """Eq. (5) for all six joints at once, vectorised over joints and harmonics."""

    def __init__(self, profile: TrajectoryProfile) -> None:
        n_h = max(profile.walk[jt].series.n_terms for jt in JOINT_TYPES)
        self.k = np.arange(1, n_h + 1, dtype=float)
        self.a0 = np.zeros(N_JOINTS)
        self.a = np.zeros((N_JOINTS, n_h))
        self.b = np.zeros((N_JOINTS, n_h))
        self.offset = np.zeros(N_JOINTS)
        for i, jt in enumerate(TYPE_OF_JOINT):
            w = profile.walk[jt]
            s = w.series
            self.a0[i] = w.gain * s.a[0]
            self.a[i, : s.n_terms] = np.array(s.a[1:]) * w.gain
            self.b[i, : s.n_terms] = np.array(s.b) * w.gain
            self.offset[i] = w.offset_deg

    def angles_deg(self, theta: np.ndarray, r: float) -> np.ndarray:
        kx = np.multiply.outer(theta, self.k)
        series = self.a0 + (self.a * np.cos(kx) + self.b * np.sin(kx)).sum(axis=1)
        return r * series + self.offset

    def slopes_deg_per_rad(self, theta: np.ndarray, r: float) -> np.ndarray:
        kx = np.multiply.outer(theta, self.k)
        return r * (self.k * (self.b * np.cos(kx) - self.a * np.sin(kx))).sum(axis=1)


def check_profile(cfg: MotionConfig) -> str:
    """Why this profile would need the limiter (empty string: it fits by design).

    Checks, over a dense phase grid, the walking pattern at the extreme allowed amplitudes
    and frequencies, the blend-in/out from standing, and both sit/stand motions: angles inside
    the limits and velocities below the velocity limit with a 5 % margin.
    """
    lim = cfg.limits
    c = cfg.cpg
    try:
        ss = SitStandTrajectory(cfg.profile, cfg.sit_stand_duration_s)
    except ValueError as exc:
        return f"sit/stand: {exc}"
    walk = WalkingPattern(cfg.profile)
    # the limiter enforces min(max_velocity, max_step / dt): check against the tighter one
    vmax = np.minimum(lim.max_velocity_deg_s, lim.max_step_deg / cfg.control_period_s) * 0.95
    phase = np.linspace(0, 2 * math.pi, 721)
    for r in (c.amplitude_min, c.amplitude_max):
        for x in phase:
            q = walk.angles_deg(np.full(N_JOINTS, x), r)
            if np.any(q < lim.min_angle_deg) or np.any(q > lim.max_angle_deg):
                i = int(np.argmax((q < lim.min_angle_deg) | (q > lim.max_angle_deg)))
                return (f"walking at amplitude {r:g} reaches {q[i]:.1f} deg on joint "
                        f"{TYPE_OF_JOINT[i]}, outside [{lim.min_angle_deg[i]:g}, "
                        f"{lim.max_angle_deg[i]:g}]")
            v = np.abs(walk.slopes_deg_per_rad(np.full(N_JOINTS, x), r)) * c.omega_max_rad_s
            if np.any(v > vmax):
                i = int(np.argmax(v - vmax))
                return (f"walking at the fastest allowed speed needs {v[i]:.0f} deg/s on "
                        f"{TYPE_OF_JOINT[i]}, above 95 % of the velocity/step limit")
    # blend from standing: worst case |dlambda/dt| * |q_w| + |dq_w/dt| (lambda' <= 1.5/T)
    for x in phase:
        th = np.full(N_JOINTS, x)
        v = (1.5 / c.ramp_period_s * np.abs(walk.angles_deg(th, c.amplitude0))
             + np.abs(walk.slopes_deg_per_rad(th, c.amplitude0)) * c.omega0_rad_s)
        if np.any(v > vmax):
            i = int(np.argmax(v - vmax))
            return f"blending walking in from standing needs {v[i]:.0f} deg/s on joint " \
                   f"{TYPE_OF_JOINT[i]}"
    dt = cfg.control_period_s
    times = np.arange(0.0, cfg.sit_stand_duration_s + dt / 2, dt)
    for up in (True, False):
        qs = np.array([ss.nominal(t, up) for t in times])
        if np.any(qs < lim.min_angle_deg - 1e-9) or np.any(qs > lim.max_angle_deg + 1e-9):
            bad = np.argwhere((qs < lim.min_angle_deg - 1e-9) | (qs > lim.max_angle_deg + 1e-9))
            i = int(bad[0][1])
            return (f"sitting posture {ss.sit_posture_deg[i]:.1f} deg on joint "
                    f"{TYPE_OF_JOINT[i]} is outside [{lim.min_angle_deg[i]:g}, "
                    f"{lim.max_angle_deg[i]:g}]")
        v = np.abs(np.diff(qs, axis=0)) / dt
        if np.any(v > vmax):
            i = int(np.argmax(v.max(axis=0) - vmax))
            return (f"sit/stand in {cfg.sit_stand_duration_s:g} s needs {v.max():.0f} deg/s on "
                    f"{TYPE_OF_JOINT[i]}")
    return ""
