"""The motion controller: intents in, one limited setpoint per control tick out.

It owns the FSM, the CPG, the trajectories and the safety limiter, and is the only producer of
``Tick.q_cmd_deg``, the value the motion process may put on the bus. It is pure and
deterministic (time is the tick count), not thread-safe: call it from one loop thread.

Safety behaviour, in one place:
- At construction it infers the posture from the measured angles and *holds* it; a restart
  never resumes a motion. A posture that is neither sitting nor standing gives ``held``
  (unlatched): only "stand up" / "sit down" then move, from the measured angles.
- Every motion starts from where the joints are (the last command, which tracks the measured
  angles) and fades any mismatch out, so there is never a jump.
- A motion ends only when the measured joints reach the target posture and are at rest; if
  they do not within ``settle_timeout_s`` after the nominal duration, or the tracking error
  stays above ``max_tracking_error_deg``, the controller faults to ``held``.
- ``held`` means hold position (the H3's "motor stopped" mode, ``Tick.hold``), never limp.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from transitions import MachineError

from appliance.motion.config import MotionConfig
from appliance.motion.cpg import Cpg, smooth_ramp
from appliance.motion.fsm import (
    INTENTS,
    WALKING_STATES,
    FsmModel,
    build_machine,
    refusal,
)
from appliance.motion.joints import N_JOINTS, TYPE_OF_JOINT
from appliance.motion.limits import SafetyLimiter
from appliance.motion.trajectories import SitStandTrajectory, WalkingPattern

log = logging.getLogger(__name__)

# A measurement outside the device's mechanical range (plus a margin for sensor offsets) or
# faster than any joint can move is a broken sensor or a corrupted frame, not a posture.
_MECHANICAL_RANGE_DEG = {"hip": (-30.0, 105.0), "knee": (-5.0, 105.0), "ankle": (-30.0, 30.0)}
_PLAUSIBLE_MARGIN_DEG = 10.0
_PLAUSIBLE_VELOCITY_DEG_S = 1000.0


@dataclass(frozen=True)
class IntentResult:
    accepted: bool
    reason: str = ""
    #: The kind of refusal (``fsm.Refusal.code``, or the motion process's own): what the
    #: wearer is told in a few words. "" when accepted.
    code: str = ""

    def as_text(self) -> str:
        return "accepted" if self.accepted else f"refused: {self.reason}"


@dataclass(frozen=True)
class Tick:
    t_s: float
    state: str
    lam: float
    omega: float
    r: float
    theta: np.ndarray
    q_des_deg: np.ndarray  # planner output, before limits
    q_cmd_deg: np.ndarray  # after limits: the only value that may reach the bus
    hold: bool  # True: send "motor stopped" (H3 control type 5)


class MotionController:
    def __init__(self, config: MotionConfig, measured_angle_deg: np.ndarray | None = None
                 ) -> None:
        self.config = config
        self.dt_s = config.control_period_s
        self._plausible_min_deg = np.array(
            [_MECHANICAL_RANGE_DEG[t][0] - _PLAUSIBLE_MARGIN_DEG for t in TYPE_OF_JOINT])
        self._plausible_max_deg = np.array(
            [_MECHANICAL_RANGE_DEG[t][1] + _PLAUSIBLE_MARGIN_DEG for t in TYPE_OF_JOINT])
        self.cpg = Cpg(config.cpg)
        self.walking = WalkingPattern(config.profile)
        self.sit_stand = SitStandTrajectory(config.profile, config.sit_stand_duration_s)
        self.stand_posture_deg = self.sit_stand.stand_posture_deg
        self.sit_posture_deg = self.sit_stand.sit_posture_deg
        if measured_angle_deg is None:
            measured_angle_deg = (self.sit_posture_deg if config.initial_state == "sit"
                                  else self.stand_posture_deg)
        q0_checked = self._validated(measured_angle_deg, np.zeros(N_JOINTS))
        q0 = q0_checked[0] if q0_checked else np.zeros(N_JOINTS)
        self.limiter = SafetyLimiter(config.limits, self.dt_s, q0)
        self._tick = 0
        self._entered_tick = 0
        self._latched = False
        self.fault_reason = ""
        self._hold_deg = q0.copy()
        self._anchor_deg = q0.copy()
        self._lam = 0.0
        self._lam_rate = 0.0  # d lambda / dt at the end of the last tick
        self._lam_start = 1.0
        self._lam_rate_start = 0.0
        self._walk_base_deg = q0.copy()  # the standing posture walking blends from
        self._last_cmd = self.limiter.previous_deg.copy()
        self._last_meas = q0.copy()
        self._tracking_bad_ticks = 0
        self.transitions_log: list[tuple[float, str, str]] = []
        self._fsm = FsmModel()
        self._current_state = ""
        posture = self.infer_posture(q0) if q0_checked else None
        self._machine = build_machine(self._fsm, posture or "held",
                                      after_state_change=self._on_state_change)
        self._current_state = self.state
        if not q0_checked:
            self._latched = True
            self.fault_reason = "start-up measurement invalid"
            log.warning("motion: %s; holding until reset", self.fault_reason)
        elif posture is None:
            self.fault_reason = "start-up posture is neither sitting nor standing"
            log.warning("motion: %s; holding", self.fault_reason)

    # -- queries --------------------------------------------------------------------------
    @property
    def state(self) -> str:
        return self._fsm.state

    @property
    def latched(self) -> bool:
        return self._latched

    @property
    def t_s(self) -> float:
        return self._tick * self.dt_s

    def infer_posture(self, q_meas_deg: np.ndarray) -> str | None:
        tol = self.config.infer_tolerance_deg
        if np.max(np.abs(q_meas_deg - self.stand_posture_deg)) <= tol:
            return "stand"
        if np.max(np.abs(q_meas_deg - self.sit_posture_deg)) <= tol:
            return "sit"
        return None

    # -- inputs ---------------------------------------------------------------------------
    def handle_intent(self, intent: object) -> IntentResult:
        """Apply a voice intent now; never raises, never moves unless the FSM allows it."""
        if not isinstance(intent, str) or intent not in INTENTS:
            return IntentResult(False, f"unknown intent {intent!r}", "unknown_intent")
        refused = refusal(self.state, intent, latched=self._latched,
                          fault_reason=self.fault_reason)
        if refused is not None:
            return IntentResult(False, refused.text, refused.code)
        if intent in ("speed_up", "slow_down"):
            change = self.cpg.propose_speed(intent)
            if not change.accepted:
                return IntentResult(False, change.reason, "speed_limit")
            self.cpg.apply_speed(change)
        try:
            getattr(self._fsm, intent)()
        except MachineError as exc:  # the table and the machine disagree: refuse, log loudly
            log.error("motion: FSM refused %s in %s despite the table: %s", intent, self.state,
                      exc)
            return IntentResult(False, f"not allowed in state {self.state}", "still_moving")
        return IntentResult(True)

    def fault(self, reason: str) -> None:
        """Protective hold, latched until ``reset``."""
        self._latched = True
        self.fault_reason = reason
        if self.state != "held":
            log.warning("motion: fault in %s: %s; holding", self.state, reason)
        self._hold_deg = self._last_meas.copy()
        self._fsm.fault()  # type: ignore[attr-defined]

    def reset(self) -> IntentResult:
        """Clear a latched fault and re-infer the posture. Never starts a motion."""
        if self.state != "held":
            return IntentResult(False, f"nothing to reset (state {self.state})")
        self._latched = False
        posture = self.infer_posture(self._last_meas)
        if posture is None:
            self.fault_reason = "posture unknown"
            return IntentResult(True, "posture neither sitting nor standing: holding; "
                                "say 'stand up' or 'sit down'")
        self.fault_reason = ""
        if posture == "sit":
            self._fsm.reset_to_sit()  # type: ignore[attr-defined]
        else:
            self._fsm.reset_to_stand()  # type: ignore[attr-defined]
        return IntentResult(True, f"posture {posture}")

    def controlled_stop(self, reason: str) -> IntentResult:
        """Ramp walking down to standing (e.g. the voice process went silent)."""
        if self.state in ("initiation", "walk"):
            log.warning("motion: controlled stop: %s", reason)
            self._fsm.controlled_stop()  # type: ignore[attr-defined]
            return IntentResult(True, reason)
        return IntentResult(False, f"not walking (state {self.state})")

    # -- state entry ----------------------------------------------------------------------
    def _on_state_change(self) -> None:
        state = self.state
        if state == self._current_state:
            return  # internal transition (speed change, maintain): nothing restarts
        previous, self._current_state = self._current_state, state
        self._entered_tick = self._tick
        self._tracking_bad_ticks = 0
        if previous == "held":
            # while held the H3 holds wherever the joints are: everything after it starts
            # from the measured angles, never from a command kept from before the fault
            self.limiter.rebase(self._last_meas)
            self._last_cmd = self.limiter.previous_deg.copy()
        self._anchor_deg = self._last_cmd.copy()
        if state == "initiation":
            self.cpg.reset()  # every walk starts at the default speed and Table 1's phases
            self._walk_base_deg = self._anchor_deg.copy()
        elif state == "completion":
            self._lam_start, self._lam_rate_start = self._lam, self._lam_rate
        elif state == "held":
            self._hold_deg = self._last_meas.copy()
        elif state in ("sit", "stand"):
            self._hold_deg = self._last_cmd.copy()
        self.transitions_log.append((self.t_s, state, self.fault_reason))

    def _validated(self, angle: object, velocity: object
                   ) -> tuple[np.ndarray, np.ndarray] | None:
        """Measured angles/velocities as float arrays, or None if they are not plausible."""
        try:
            q = np.asarray(angle)
            v = np.asarray(velocity)
            if q.dtype.kind not in "iuf" or v.dtype.kind not in "iuf":
                return None
            q, v = q.astype(float), v.astype(float)
        except (TypeError, ValueError):
            return None
        if q.shape != (N_JOINTS,) or v.shape != (N_JOINTS,):
            return None
        # NaN compares False, so these range checks also refuse NaN and infinities
        if not (((q >= self._plausible_min_deg) & (q <= self._plausible_max_deg)).all()
                and (np.abs(v) <= _PLAUSIBLE_VELOCITY_DEG_S).all()):
            return None
        return q, v

    # -- the control tick -----------------------------------------------------------------
    def step(self, measured_angle_deg: object, measured_velocity_deg_s: object) -> Tick:
        """One control period: closed-loop checks, then the next limited setpoint."""
        checked = self._validated(measured_angle_deg, measured_velocity_deg_s)
        if checked is None:
            self.fault("measured angles or velocities invalid")
            q_meas, v_meas = self._last_meas, np.zeros(N_JOINTS)
        else:
            q_meas, v_meas = checked
        self._last_meas = q_meas
        self._tick += 1
        self._supervise(q_meas, v_meas)

        state = self.state
        dt = self.dt_s
        tau = (self._tick - self._entered_tick - 1) * dt  # time since entering, at tick start
        cfg = self.config
        ramp_t = cfg.cpg.ramp_period_s
        hold = False
        if state in WALKING_STATES:
            if state == "initiation":
                lams = [smooth_ramp((tau + f * dt) / ramp_t) for f in (0.0, 0.5, 1.0)]
                s_end = min((tau + dt) / ramp_t, 1.0)
                self._lam_rate = 6.0 * s_end * (1.0 - s_end) / ramp_t
                base = self._walk_base_deg
            elif state == "completion":
                lams = [self._ramp_down(tau + f * dt) for f in (0.0, 0.5, 1.0)]
                h = 1e-4
                self._lam_rate = (self._ramp_down(tau + dt + h) - lams[2]) / h
                fade = 1.0 - smooth_ramp((tau + dt) / ramp_t)
                base = self.stand_posture_deg + fade * (self._walk_base_deg
                                                        - self.stand_posture_deg)
            else:
                lams = [1.0, 1.0, 1.0]
                self._lam_rate = 0.0
                base = self._walk_base_deg
            self.cpg.step(dt, *lams)
            self._lam = lams[2]
            q_walk = self.walking.angles_deg(np.array(self.cpg.theta), self.cpg.r)
            q_des = base + self._lam * (q_walk - base)
        elif state in ("standing_up", "sitting_down"):
            self._lam = 0.0
            q_des = self.sit_stand.command(tau + dt, state == "standing_up", self._anchor_deg)
        elif state == "held":
            # the H3 holds its measured angles (Tick.hold); the command follows them so that
            # whatever comes after the hold starts exactly where the joints are
            self._lam = 0.0
            hold = True
            self._hold_deg = q_meas
            self.limiter.rebase(q_meas)
            q_des = q_meas
            tick = Tick(self._tick * dt, state, 0.0, self.cpg.omega, self.cpg.r,
                        np.array(self.cpg.theta), q_des.copy(), self.limiter.previous_deg.copy(),
                        hold)
            self._last_cmd = self.limiter.previous_deg.copy()
            self._tracking_bad_ticks = 0
            return tick
        else:  # sit, stand: hold the posture in position control
            self._lam = 0.0
            q_des = self._hold_deg
        q_cmd = self.limiter.apply(q_des)
        self._last_cmd = q_cmd
        self._check_tracking(q_cmd, q_meas)
        return Tick(self._tick * dt, state, self._lam, self.cpg.omega, self.cpg.r,
                    np.array(self.cpg.theta), np.array(q_des, dtype=float), q_cmd, hold)

    def _ramp_down(self, tau_s: float) -> float:
        """Walk -> stop ramp: a cubic Hermite from the current lambda and its slope to 0 with
        zero slope over T, so that "stop" during initiation (lambda still rising) keeps the
        joint velocities continuous; from full walking it is exactly 1 - smooth_ramp."""
        ramp_t = self.config.cpg.ramp_period_s
        x = min(max(tau_s / ramp_t, 0.0), 1.0)
        h00 = 2 * x**3 - 3 * x**2 + 1
        h10 = x**3 - 2 * x**2 + x
        lam = self._lam_start * h00 + ramp_t * self._lam_rate_start * h10
        return min(max(lam, 0.0), 1.0)

    def _supervise(self, q_meas: np.ndarray, v_meas: np.ndarray) -> None:
        """Closed-loop completion of motions, and their timeouts."""
        state = self.state
        cfg = self.config
        elapsed = (self._tick - self._entered_tick) * self.dt_s
        if state == "initiation":
            if elapsed >= cfg.cpg.ramp_period_s - 1e-9:
                self._fsm.motion_done()  # type: ignore[attr-defined]
            return
        if state == "standing_up":
            target, nominal = self.stand_posture_deg, cfg.sit_stand_duration_s
        elif state == "sitting_down":
            target, nominal = self.sit_posture_deg, cfg.sit_stand_duration_s
        elif state == "completion":
            target, nominal = self.stand_posture_deg, cfg.cpg.ramp_period_s
        else:
            return
        if elapsed < nominal - 1e-9:
            return
        reached = (np.max(np.abs(q_meas - target)) <= cfg.posture_tolerance_deg
                   and np.max(np.abs(v_meas)) <= cfg.settle_velocity_deg_s)
        if reached:
            self._fsm.motion_done()  # type: ignore[attr-defined]
        elif elapsed > nominal + cfg.settle_timeout_s:
            worst = float(np.max(np.abs(q_meas - target)))
            self.fault(f"{state} did not reach its posture within "
                       f"{nominal + cfg.settle_timeout_s:g} s (off by {worst:.1f} deg)")

    def _check_tracking(self, q_cmd: np.ndarray, q_meas: np.ndarray) -> None:
        if self.state == "held":
            self._tracking_bad_ticks = 0
            return
        err = float(np.max(np.abs(q_cmd - q_meas)))
        if err > self.config.max_tracking_error_deg:
            self._tracking_bad_ticks += 1
            limit = math.ceil(self.config.tracking_error_time_s / self.dt_s)
            if self._tracking_bad_ticks >= limit:
                self.fault(f"joints do not follow the command (error {err:.1f} deg)")
        else:
            self._tracking_bad_ticks = 0
