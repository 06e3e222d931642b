"""Safety limiter: the last line of defence between the planner and the bus.

Every setpoint passes through ``SafetyLimiter.apply``: first the per-joint angle range (the
H3's accepted angles), then a rate limit against the previous *command* of
min(max_velocity * dt, max_step) per tick. Rate-limiting towards a target that is already
inside the (convex) range keeps the result inside it, so the two checks compose. Trajectories
are designed to stay inside the limits (``trajectories.check_profile``); any clamp that still
happens is counted per joint and per kind, and reported, never silent. NaN or infinite input
is replaced by the previous command (hold) and counted.
"""

from __future__ import annotations

import logging

import numpy as np

from appliance.motion.config import JointLimits
from appliance.motion.joints import JOINTS, N_JOINTS

log = logging.getLogger(__name__)


class SafetyLimiter:
    def __init__(self, limits: JointLimits, dt_s: float, initial_deg: np.ndarray) -> None:
        self.limits = limits
        self.max_step_deg = np.minimum(limits.max_velocity_deg_s * dt_s, limits.max_step_deg)
        self.previous_deg = self._safe_reference(initial_deg)
        self.angle_clamps = np.zeros(N_JOINTS, dtype=np.int64)
        self.rate_clamps = np.zeros(N_JOINTS, dtype=np.int64)
        self.non_finite = 0
        self._logged: set[str] = set()

    def _safe_reference(self, current_deg: np.ndarray) -> np.ndarray:
        q = np.asarray(current_deg, dtype=float)
        lo, hi = self.limits.min_angle_deg, self.limits.max_angle_deg
        # a non-finite reference would make every later command NaN: use the middle of the
        # range instead (the caller is holding in that case and never sends it)
        q = np.where(np.isfinite(q), q, (lo + hi) / 2)
        return np.minimum(np.maximum(q, lo), hi)

    def rebase(self, current_deg: np.ndarray) -> None:
        """Take a new reference: the measured angles, while the H3 holds on its own."""
        self.previous_deg = self._safe_reference(current_deg)

    def apply(self, q_des_deg: np.ndarray) -> np.ndarray:
        lim = self.limits
        q = np.asarray(q_des_deg, dtype=float)
        if not np.all(np.isfinite(q)):
            self.non_finite += 1
            self._once("non_finite", "non-finite setpoint replaced by the previous command")
            q = np.where(np.isfinite(q), q, self.previous_deg)
        clamped = np.minimum(np.maximum(q, lim.min_angle_deg), lim.max_angle_deg)
        out_of_range = clamped != q
        if out_of_range.any():
            self.angle_clamps += out_of_range
            self._once("angle", "setpoint clamped to the angle limits on "
                       + ",".join(j for j, b in zip(JOINTS, out_of_range, strict=True) if b))
        step = clamped - self.previous_deg
        limited = np.minimum(np.maximum(step, -self.max_step_deg), self.max_step_deg)
        too_fast = limited != step
        if too_fast.any():
            self.rate_clamps += too_fast
            self._once("rate", "setpoint rate-limited on "
                       + ",".join(j for j, b in zip(JOINTS, too_fast, strict=True) if b))
        out = self.previous_deg + limited
        self.previous_deg = out
        return out.copy()  # callers must not be able to move the limiter's reference

    @property
    def total_clamps(self) -> int:
        return int(self.angle_clamps.sum() + self.rate_clamps.sum() + self.non_finite)

    def report(self) -> dict[str, object]:
        return {
            "angle_clamps": dict(zip(JOINTS, self.angle_clamps.tolist(), strict=True)),
            "rate_clamps": dict(zip(JOINTS, self.rate_clamps.tolist(), strict=True)),
            "non_finite": self.non_finite,
            "total": self.total_clamps,
        }

    def _once(self, kind: str, message: str) -> None:
        # log the first occurrence of each kind; counts are in report()
        if kind not in self._logged:
            self._logged.add(kind)
            log.warning("limiter: %s (further clamps are counted, not logged)", message)
