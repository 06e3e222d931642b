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
    refusal_reason,
)
from appliance.motion.joints import N_JOINTS
from appliance.motion.limits import SafetyLimiter
from appliance.motion.trajectories import SitStandTrajectory, WalkingPattern

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class IntentResult:
    accepted: bool
    reason: str = ""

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
        self.cpg = Cpg(config.cpg)
        self.walking = WalkingPattern(config.profile)
        self.sit_stand = SitStandTrajectory(config.profile, config.sit_stand_duration_s)
        self.stand_posture_deg = self.sit_stand.stand_posture_deg
        self.sit_posture_deg = self.sit_stand.sit_posture_deg
        if measured_angle_deg is None:
            measured_angle_deg = (self.sit_posture_deg if config.initial_state == "sit"
                                  else self.stand_posture_deg)
        q0 = np.asarray(measured_angle_deg, dtype=float).reshape(N_JOINTS)
        self.limiter = SafetyLimiter(config.limits, self.dt_s, q0)
        self._tick = 0
        self._entered_tick = 0
        self._latched = False
        self.fault_reason = ""
        self._hold_deg = q0.copy()
        self._anchor_deg = q0.copy()
        self._lam = 0.0
        self._lam_start = 1.0
        self._last_cmd = self.limiter.previous_deg.copy()
        self._last_meas = q0.copy()
        self._tracking_bad_ticks = 0
        self.transitions_log: list[tuple[float, str, str]] = []
        self._fsm = FsmModel()
        self._current_state = ""
        posture = self.infer_posture(q0) if np.all(np.isfinite(q0)) else None
        self._machine = build_machine(self._fsm, posture or "held",
                                      after_state_change=self._on_state_change)
        self._current_state = self.state
        if posture is None:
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
            return IntentResult(False, f"unknown intent {intent!r}")
        reason = refusal_reason(self.state, intent, latched=self._latched,
                                fault_reason=self.fault_reason)
        if reason is not None:
            return IntentResult(False, reason)
        if intent in ("speed_up", "slow_down"):
            change = self.cpg.propose_speed(intent)
            if not change.accepted:
                return IntentResult(False, change.reason)
            self.cpg.apply_speed(change)
        try:
            getattr(self._fsm, intent)()
        except MachineError as exc:  # the table and the machine disagree: refuse, log loudly
            log.error("motion: FSM refused %s in %s despite the table: %s", intent, self.state,
                      exc)
            return IntentResult(False, f"not allowed in state {self.state}")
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
        self.limiter.rebase(self._last_meas)
        self._hold_deg = self._last_meas.copy()
        if posture == "sit":
            self._fsm.reset_to_sit()  # type: ignore[attr-defined]
        elif posture == "stand":
            self._fsm.reset_to_stand()  # type: ignore[attr-defined]
        else:
            self.fault_reason = "posture unknown"
            return IntentResult(True, "posture neither sitting nor standing: holding; "
                                "say 'stand up' or 'sit down'")
        self.fault_reason = ""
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
        self._current_state = state
        self._entered_tick = self._tick
        self._anchor_deg = self._last_cmd.copy()
        self._tracking_bad_ticks = 0
        if state == "initiation":
            self.cpg.reset()  # every walk starts at the default speed and Table 1's phases
        elif state == "completion":
            self._lam_start = self._lam
        elif state == "held":
            self._hold_deg = self._last_meas.copy()
        elif state in ("sit", "stand"):
            self._hold_deg = self._last_cmd.copy()
        self.transitions_log.append((self.t_s, state, self.fault_reason))

    # -- the control tick -----------------------------------------------------------------
    def step(self, measured_angle_deg: np.ndarray, measured_velocity_deg_s: np.ndarray
             ) -> Tick:
        """One control period: closed-loop checks, then the next limited setpoint."""
        q_meas = np.asarray(measured_angle_deg, dtype=float)
        v_meas = np.asarray(measured_velocity_deg_s, dtype=float)
        if (q_meas.shape != (N_JOINTS,) or v_meas.shape != (N_JOINTS,)
                or not math.isfinite(float(q_meas.sum() + v_meas.sum()))):
            self.fault("measured angles or velocities invalid")
            q_meas = self._last_meas
            v_meas = np.zeros(N_JOINTS)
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
            elif state == "completion":
                lams = [self._lam_start * (1.0 - smooth_ramp((tau + f * dt) / ramp_t))
                        for f in (0.0, 0.5, 1.0)]
            else:
                lams = [1.0, 1.0, 1.0]
            self.cpg.step(dt, *lams)
            self._lam = lams[2]
            q_walk = self.walking.angles_deg(np.array(self.cpg.theta), self.cpg.r)
            base = self._anchor_deg if state == "initiation" else self.stand_posture_deg
            q_des = base + self._lam * (q_walk - base)
        elif state in ("standing_up", "sitting_down"):
            self._lam = 0.0
            q_des = self.sit_stand.command(tau + dt, state == "standing_up", self._anchor_deg)
        elif state == "held":
            self._lam = 0.0
            hold = True
            q_des = self._hold_deg
        else:  # sit, stand: hold the posture in position control
            self._lam = 0.0
            q_des = self._hold_deg
        q_cmd = self.limiter.apply(q_des)
        self._last_cmd = q_cmd
        self._check_tracking(q_cmd, q_meas)
        return Tick(self._tick * dt, state, self._lam, self.cpg.omega, self.cpg.r,
                    np.array(self.cpg.theta), np.array(q_des, dtype=float), q_cmd, hold)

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
