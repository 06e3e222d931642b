"""Host-side Exo-H3 driver on a python-can bus.

What it does, in the order a wearer would feel it:

* ``start()``: hold (control type 5) first, so a restarted host never inherits a motion;
  select high-resolution feedback (85 = 3); send the accepted angles (75, 80); read clean
  status bursts until the posture is measured; only then, if asked, enable position control
  with the measured angles as the first setpoint (72 before 71 = 1: never a jump).
* ``wait_cycle()``: the 10 ms cycle is clocked by the exoskeleton's status burst (frame 59
  closes it); when bursts stop, a local timer keeps ticking on the 10 ms grid so the motion
  loop can keep holding and the driver can notice the loss.
* Faults (feedback lost > 30 ms, a joint failure or all-blocked state, bus error or interface
  down) are reported as typed events, and the driver itself latches hold: position setpoints
  are refused until the motion process explicitly calls ``enable_position_control`` again.
  When feedback returns the driver says so (``FeedbackRestored``) but never re-enables motion.
* While feedback is missing it re-sends the communication mode (and accepted angles, in case
  the controller rebooted with its defaults) to recover the link, as the reference driver does.

Thread use: one thread (the motion loop) calls ``wait_cycle``/``send_setpoints``; ``hold`` may
be called from any thread (the e-stop button), sends immediately and wins over setpoints.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import can
import numpy as np
import numpy.typing as npt

from appliance.can import h3_protocol as p
from appliance.can.config import CanConfig
from appliance.condition_log import ConditionLog, quiet_library_retries

log = logging.getLogger(__name__)

SEND_TIMEOUT_S = 0.002
MAX_BACKLOG_FRAMES = 1000  # bounds the drain of a backlog (100 bursts)


# --- configuration ---------------------------------------------------------------------


@dataclass(frozen=True)
class H3DriverConfig:
    """Everything the driver needs; build it with ``from_configs`` in the appliance."""

    #: frames 75/80: the controller's own clamp (whole degrees, wire order)
    min_accepted_angle_deg: tuple[int, ...]
    max_accepted_angle_deg: tuple[int, ...]
    #: the software limits every q_cmd must already respect (float degrees, wire order)
    min_command_angle_deg: tuple[float, ...]
    max_command_angle_deg: tuple[float, ...]
    control_period_s: float = 0.01
    feedback_timeout_s: float = 0.03
    startup_timeout_s: float = 2.0
    startup_bursts: int = 3
    max_start_offset_deg: float = 1.5
    recovery_resend_period_s: float = 0.1
    battery_low_v: float = 17.0
    #: while the bus is down, reopen it (if a factory was given) this often
    bus_retry_period_s: float = 1.0

    @classmethod
    def from_configs(cls, can_config: CanConfig, min_angle_deg: npt.ArrayLike,
                     max_angle_deg: npt.ArrayLike, control_period_s: float = 0.01,
                     **overrides: float) -> H3DriverConfig:
        """From ``[can]`` plus the motion limits (``MotionConfig.limits``)."""
        from appliance.can.config import accepted_angles_from_limits

        lo_i, hi_i = accepted_angles_from_limits(min_angle_deg, max_angle_deg)
        fields: dict[str, object] = {
            "startup_timeout_s": can_config.startup_timeout_s,
            "startup_bursts": can_config.startup_bursts,
            "max_start_offset_deg": can_config.max_start_offset_deg,
            "recovery_resend_period_s": can_config.recovery_resend_period_s,
            "battery_low_v": can_config.battery_low_v,
        }
        fields.update(overrides)
        return cls(
            min_accepted_angle_deg=lo_i, max_accepted_angle_deg=hi_i,
            min_command_angle_deg=tuple(float(v) for v in np.asarray(min_angle_deg).ravel()),
            max_command_angle_deg=tuple(float(v) for v in np.asarray(max_angle_deg).ravel()),
            control_period_s=control_period_s, **fields,  # type: ignore[arg-type]
        )


def feedback_filters() -> list[dict[str, int | bool]]:
    """Kernel receive filters: exactly the standard-ID frames the driver reads (50-59)."""
    return [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in p.FEEDBACK_IDS]


def open_bus(interface: str, channel: str) -> can.BusABC:
    """Open a python-can bus for the H3 link (kernel filters applied by the driver)."""
    return can.Bus(interface=interface, channel=channel, receive_own_messages=False)


# --- events ----------------------------------------------------------------------------


@dataclass(frozen=True)
class FeedbackLost:
    silent_s: float


@dataclass(frozen=True)
class FeedbackRestored:
    lost_for_s: float


@dataclass(frozen=True)
class JointFailure:
    joint: str
    exo_state: int


@dataclass(frozen=True)
class AllJointsBlocked:
    exo_state: int


@dataclass(frozen=True)
class BusError:
    """A send or receive failed (python-can ``CanError`` or ``OSError``)."""

    operation: str
    detail: str


@dataclass(frozen=True)
class InterfaceDown:
    detail: str


@dataclass(frozen=True)
class InterfaceUp:
    down_for_s: float


@dataclass(frozen=True)
class BatteryLow:
    battery_v: float


@dataclass(frozen=True)
class SetpointRefused:
    """A q_cmd outside the software limits (a bug upstream): not sent, hold latched."""

    detail: str


DriverEvent = (FeedbackLost | FeedbackRestored | JointFailure | AllJointsBlocked | BusError
               | InterfaceDown | InterfaceUp | BatteryLow | SetpointRefused)
#: events after which the driver has latched hold by itself
FAULT_EVENTS = (FeedbackLost, JointFailure, AllJointsBlocked, BusError, InterfaceDown,
                SetpointRefused)


class DriveMode(enum.Enum):
    UNCONFIGURED = "unconfigured"
    HOLD = "hold"  # control type 5 sent: the H3 holds its measured angles
    POSITION = "position"  # control type 1 sent: setpoints are followed
    DISABLED = "disabled"  # control type 0 sent (explicit shutdown only)


class StartupError(RuntimeError):
    """Start-up could not complete; the H3 was left in hold (or never configured)."""


@dataclass(frozen=True)
class Cycle:
    """One 10 ms cycle as the motion loop sees it."""

    t_s: float  # monotonic time the cycle began
    clocked_by_burst: bool  # False: the local timer fired (no burst in time)
    feedback: p.Feedback | None  # the burst that clocked this cycle
    latest_feedback: p.Feedback | None  # the newest clean burst, maybe stale
    feedback_age_s: float  # now minus latest_feedback.timestamp_s (inf if none yet)
    feedback_ok: bool  # the link is not in the lost state
    mode: DriveMode
    events: tuple[DriverEvent, ...]


@dataclass
class DriverStats:
    bursts: int = 0
    timer_cycles: int = 0
    frames_sent: int = 0
    send_failures: int = 0
    setpoints_sent: int = 0
    holds_sent: int = 0
    feedback_losses: int = 0
    recovery_resends: int = 0
    stale_bursts_skipped: int = 0  # bursts superseded by a newer one already queued
    bus_reopens: int = 0
    last_send_s: float = 0.0  # encode + send of the last setpoint frame (benchmark hook)
    max_send_s: float = 0.0
    rejections: p.RejectionCounter = field(default_factory=p.RejectionCounter)


# --- the driver ------------------------------------------------------------------------


class H3Driver:
    def __init__(self, bus: can.BusABC, config: H3DriverConfig, *,
                 bus_factory: Callable[[], can.BusABC] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self._bus = bus
        self._bus_factory = bus_factory
        self._clock = clock
        self._send_lock = threading.Lock()
        self._event_lock = threading.Lock()
        self._assembler = p.BurstAssembler()
        self.stats = DriverStats()
        self.mode = DriveMode.UNCONFIGURED
        self._events: list[DriverEvent] = []
        self._latest: p.Feedback | None = None
        self._lost = True  # no feedback yet: nothing to trust
        self._ever_had_feedback = False
        self._lost_since_s = clock()
        self._last_resend_s = -1e9
        self._bus_down_since_s: float | None = None
        self._last_reopen_s = -1e9
        quiet_library_retries()  # python-can would log an ERROR on every reopen attempt
        self._reopen_log = ConditionLog(log, "H3 link: CAN bus down, reopening",
                                        clock=self._clock)
        self._last_probe_s = -1e9
        self._failed_joint: int | None = None
        self._blocked = False
        self._battery_low = False
        now = clock()
        self._last_cycle_s = now
        self._next_deadline_s = now + config.control_period_s
        self._lo_acc = np.array(config.min_accepted_angle_deg, dtype=float)
        self._hi_acc = np.array(config.max_accepted_angle_deg, dtype=float)
        self._lo_cmd = np.array(config.min_command_angle_deg, dtype=float)
        self._hi_cmd = np.array(config.max_command_angle_deg, dtype=float)
        self._lo_cmd_f = [float(v) for v in self._lo_cmd]
        self._hi_cmd_f = [float(v) for v in self._hi_cmd]
        self._lo_acc_i = [int(v) for v in config.min_accepted_angle_deg]
        self._hi_acc_i = [int(v) for v in config.max_accepted_angle_deg]
        if self._lo_acc.size != p.N_JOINTS or self._lo_cmd.size != p.N_JOINTS:
            raise ValueError("accepted/command angle limits need six joints")
        self._apply_filters()

    # -- bus plumbing ------------------------------------------------------------------

    @property
    def bus(self) -> can.BusABC:
        return self._bus

    def _apply_filters(self) -> None:
        self._bus.set_filters(feedback_filters())  # type: ignore[arg-type]

    def _emit(self, event: DriverEvent) -> None:
        with self._event_lock:
            self._events.append(event)
        level = logging.WARNING if isinstance(event, (*FAULT_EVENTS, BatteryLow)) else (
            logging.INFO)
        log.log(level, "H3 link: %s", event)

    def _bus_failed(self, operation: str, exc: BaseException) -> None:
        self.stats.send_failures += operation == "send"
        if self._bus_down_since_s is None:
            self._bus_down_since_s = self._clock()
            self._emit(BusError(operation, f"{type(exc).__name__}: {exc}"))
            self._emit(InterfaceDown(str(exc)))
            self._latch_hold_locally()

    def _bus_alive(self) -> None:
        if self._bus_down_since_s is not None:
            down_for = self._clock() - self._bus_down_since_s
            self._bus_down_since_s = None
            self._emit(InterfaceUp(down_for))
            if self.mode is DriveMode.HOLD:
                self.hold()  # the hold latched while the bus was down, now on the wire

    def _send(self, frame: p.Frame, *, only_in_position: bool = False,
              set_mode: DriveMode | None = None) -> bool:
        """Put one frame on the bus. Mode checks and changes happen under the send lock, so
        once a hold frame is out no setpoint can follow it."""
        msg = can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                          is_extended_id=False)
        try:
            with self._send_lock:
                if set_mode is not None:
                    self.mode = set_mode
                if only_in_position and self.mode is not DriveMode.POSITION:
                    return False
                # A full transmit queue (no node acknowledging) must not eat the 10 ms cycle.
                self._bus.send(msg, timeout=SEND_TIMEOUT_S)
        except (can.CanError, OSError) as exc:
            self._bus_failed("send", exc)
            return False
        self.stats.frames_sent += 1
        if self._bus_down_since_s is not None:
            self._bus_alive()
        return True

    def _maybe_reopen(self, now: float) -> None:
        if (self._bus_factory is None or self._bus_down_since_s is None
                or now - self._last_reopen_s < self.config.bus_retry_period_s):
            return
        self._last_reopen_s = now
        try:
            with self._send_lock:
                with contextlib.suppress(can.CanError, OSError):
                    self._bus.shutdown()
                self._bus = self._bus_factory()
                self._apply_filters()
            self.stats.bus_reopens += 1
            self._reopen_log.cleared("bus reopened")
        except (can.CanError, OSError) as exc:
            self._reopen_log.failing(exc)

    # -- commands ----------------------------------------------------------------------

    def _latch_hold_locally(self) -> None:
        if self.mode is DriveMode.POSITION:
            self.mode = DriveMode.HOLD

    def _fault_hold(self) -> None:
        """On any fault: hold on the wire now (unless explicitly shut down)."""
        if self.mode is not DriveMode.DISABLED:
            self.hold()

    def hold(self) -> bool:
        """Protective stop: control type 5 on all joints; setpoints refused until re-enabled.

        Safe to call from any thread and every cycle (repeating it costs one frame).
        """
        ok = self._send(p.encode_control_type(p.ControlType.STOPPED),
                        set_mode=DriveMode.HOLD)
        self.stats.holds_sent += ok
        return ok

    def disable_motors_for_shutdown(self) -> bool:
        """Control type 0 (no motor voltage, joints go limp). Only for an explicit shutdown
        with the wearer seated or supported; never used as a protective stop."""
        return self._send(p.encode_control_type(p.ControlType.DISABLED),
                          set_mode=DriveMode.DISABLED)

    def quantize(self, q_cmd_deg: npt.ArrayLike) -> list[int] | str:
        """Whole-degree setpoint for ``q_cmd_deg``, or the reason it must not be sent.

        ``q_cmd_deg`` must already lie inside the software limits (it is the limiter's
        output); it is rounded to the nearest whole degree inside the accepted angles, which
        are the limits rounded inwards, so quantizing never widens the command.
        """
        # Plain floats: six values per tick do not pay for numpy's per-call overhead.
        try:
            if isinstance(q_cmd_deg, np.ndarray):
                q = q_cmd_deg.astype(float).ravel().tolist()
            else:
                q = [float(v) for v in np.asarray(q_cmd_deg, dtype=float).reshape(-1)]
        except (TypeError, ValueError) as exc:
            return f"not numeric: {exc}"
        if len(q) != p.N_JOINTS:
            return f"need {p.N_JOINTS} angles, got {len(q)}"
        if not all(math.isfinite(v) for v in q):
            return f"non-finite setpoint {q}"
        out = []
        for j, v in enumerate(q):
            if not self._lo_cmd_f[j] - 1e-6 <= v <= self._hi_cmd_f[j] + 1e-6:
                return (f"{p.JOINT_NAMES[j]} {v:.3f} deg outside limits "
                        f"[{self._lo_cmd_f[j]:g}, {self._hi_cmd_f[j]:g}]")
            r = p.round_half_away_from_zero(v)
            out.append(min(max(r, self._lo_acc_i[j]), self._hi_acc_i[j]))
        return out

    def send_setpoints(self, q_cmd_deg: npt.ArrayLike) -> bool:
        """Send frame 72 for the limited command ``q_cmd_deg`` (degrees, wire order).

        Returns False without sending when not in position mode (hold latched) or when the
        command is invalid; an invalid command also latches hold and emits SetpointRefused.
        """
        t0 = time.perf_counter()
        if self.mode is not DriveMode.POSITION:
            return False
        values = self.quantize(q_cmd_deg)
        if isinstance(values, str):
            self._emit(SetpointRefused(values))
            self.hold()
            return False
        frame = p.encode_position_setpoint(values)
        ok = self._send(frame, only_in_position=True)  # hold() may have won meanwhile
        self.stats.setpoints_sent += ok
        dt = time.perf_counter() - t0
        self.stats.last_send_s = dt
        self.stats.max_send_s = max(self.stats.max_send_s, dt)
        return ok

    def enable_position_control(self, start_deg: npt.ArrayLike | None = None) -> bool:
        """Switch to position control, first setpoint = the measured angles.

        ``start_deg`` (default: the latest measured angles) must be within
        ``max_start_offset_deg`` of the latest clean feedback, which must be fresh and show
        no failure state; otherwise refused (returns False, stays in hold). The setpoint goes
        out before control type 1, so the controller's first target is where the joints are.
        """
        fb = self._latest
        now = self._clock()
        if fb is None or self._lost or now - fb.timestamp_s > self.config.feedback_timeout_s:
            log.warning("position control refused: no fresh feedback")
            return False
        if fb.failed_joint is not None or fb.exo_state == p.ExoState.ALL_JOINTS_BLOCKED:
            log.warning("position control refused: exoskeleton state %d", fb.exo_state)
            return False
        if self._bus_down_since_s is not None:
            log.warning("position control refused: bus down")
            return False
        measured = fb.angles_deg
        start = measured if start_deg is None else np.asarray(start_deg, dtype=float)
        start = np.clip(start, self._lo_cmd, self._hi_cmd)
        values = self.quantize(start)
        if isinstance(values, str):
            log.warning("position control refused: %s", values)
            return False
        offset = np.abs(np.array(values, dtype=float) - measured)
        if np.any(offset > self.config.max_start_offset_deg):
            j = int(np.argmax(offset))
            log.warning("position control refused: first setpoint %s deg is %.1f deg from "
                        "measured %s on %s (limits or posture)", values, offset[j],
                        np.round(measured, 1).tolist(), p.JOINT_NAMES[j])
            return False
        if not self._send(p.encode_position_setpoint(values)):
            return False
        if not self._send(p.encode_control_type(p.ControlType.POSITION),
                          set_mode=DriveMode.POSITION):
            self.mode = DriveMode.HOLD
            return False
        log.info("position control enabled from %s deg", values)
        return True

    def _send_link_setup(self) -> bool:
        ok = self._send(p.encode_communication_mode(p.CommunicationMode.HIGH_RESOLUTION))
        ok = ok and self._send(p.encode_min_angles_accepted(self.config.min_accepted_angle_deg))
        return ok and self._send(
            p.encode_max_angles_accepted(self.config.max_accepted_angle_deg))

    # -- start-up ----------------------------------------------------------------------

    def start(self, *, enable_position: bool = True) -> p.Feedback:
        """Run the start-up sequence; returns the measured posture (a clean Feedback).

        Raises StartupError (with the H3 left in hold) when no clean posture arrives in
        ``startup_timeout_s`` or position control is refused.
        """
        cfg = self.config
        self.hold()
        self._send_link_setup()
        self._last_resend_s = self._clock()
        deadline = self._clock() + cfg.startup_timeout_s
        clean = 0
        fb: p.Feedback | None = None
        while clean < cfg.startup_bursts:
            if self._clock() >= deadline:
                raise StartupError(
                    f"no posture: {clean} of {cfg.startup_bursts} clean status bursts in "
                    f"{cfg.startup_timeout_s:g} s (rejections {self.stats.rejections.as_dict()})")
            cycle = self.wait_cycle()
            if cycle.feedback is not None:
                clean += 1
                fb = cycle.feedback
            elif not cycle.clocked_by_burst and clean:
                clean = 0  # must be consecutive
        assert fb is not None
        if fb.failed_joint is not None or fb.exo_state == p.ExoState.ALL_JOINTS_BLOCKED:
            raise StartupError(f"exoskeleton reports state {fb.exo_state}; holding")
        if enable_position and not self.enable_position_control():
            raise StartupError("position control refused (see log); holding")
        return fb

    # -- the cycle ---------------------------------------------------------------------

    def wait_cycle(self) -> Cycle:
        """Block until the next cycle: a clean burst (frame 59) or the local timer.

        The timer fires 1.5 periods after the last burst (jitter margin) or on the 10 ms grid
        while bursts are missing, and no later than the moment feedback counts as lost.
        """
        cfg = self.config
        clocked_by_burst = False
        fresh: p.Feedback | None = None
        while True:
            now = self._clock()
            deadline = self._next_deadline_s
            if not self._lost and self._latest is not None:
                deadline = min(deadline, self._latest.timestamp_s + cfg.feedback_timeout_s
                               + 1e-4)
            remaining = deadline - now
            if remaining <= 0:
                break
            msg = self._recv(remaining)
            if msg is None:
                continue
            result = self._assembler.add(msg, self._clock())
            results = result if isinstance(result, list) else [result]
            for r in results:
                if isinstance(r, p.Rejection):
                    if self.stats.rejections.add(r):
                        log.warning("H3 feedback rejected (%s): %s; counting, logged once "
                                    "per kind", r.kind.value, r.detail)
                elif isinstance(r, p.Feedback):
                    fresh = r
            if fresh is not None:
                clocked_by_burst = True
                break
        if fresh is not None:
            fresh = self._drain_backlog(fresh)
        now = self._clock()
        if fresh is not None:
            self._on_feedback(fresh)
            self._next_deadline_s = now + 1.5 * cfg.control_period_s
            self.stats.bursts += 1
        else:
            self.stats.timer_cycles += 1
            self._next_deadline_s = max(self._next_deadline_s + cfg.control_period_s,
                                        now + 0.5 * cfg.control_period_s)
        self._check_loss(now)
        if (self._bus_down_since_s is not None
                and now - self._last_probe_s >= cfg.bus_retry_period_s):
            self._last_probe_s = now
            self._fault_hold()  # probe with the one frame that is always safe to send
        self._last_cycle_s = now
        with self._event_lock:
            events, self._events = tuple(self._events), []
        latest = self._latest
        age = now - latest.timestamp_s if latest is not None else float("inf")
        return Cycle(now, clocked_by_burst, fresh, latest, age, not self._lost, self.mode,
                     events)

    def _drain_backlog(self, fresh: p.Feedback) -> p.Feedback:
        """If the loop fell behind, newer bursts are already queued in the socket: use the
        newest, so the controller never acts on feedback a cycle old (counted as skipped)."""
        for _ in range(MAX_BACKLOG_FRAMES):
            try:
                msg = self._bus.recv(timeout=0.0)
            except (can.CanError, OSError):
                break
            if msg is None:
                break
            result = self._assembler.add(msg, self._clock())
            for r in result if isinstance(result, list) else [result]:
                if isinstance(r, p.Rejection):
                    if self.stats.rejections.add(r):
                        log.warning("H3 feedback rejected (%s): %s; counting, logged once "
                                    "per kind", r.kind.value, r.detail)
                elif isinstance(r, p.Feedback):
                    self.stats.stale_bursts_skipped += 1
                    fresh = r
        return fresh

    def _recv(self, timeout_s: float) -> can.Message | None:
        try:
            msg = self._bus.recv(timeout=timeout_s)
        except (can.CanError, OSError) as exc:
            self._bus_failed("receive", exc)
            time.sleep(max(0.0, min(timeout_s, self.config.control_period_s)))
            self._maybe_reopen(self._clock())
            return None
        # A received frame does not prove the bus is up (it may have been queued before the
        # interface went down): only a successful send clears the down state.
        if msg is None and self._bus_down_since_s is not None:
            self._maybe_reopen(self._clock())
        return msg

    def _on_feedback(self, fb: p.Feedback) -> None:
        self._latest = fb
        if self._lost:
            lost_for = fb.timestamp_s - self._lost_since_s
            self._lost = False
            if self._ever_had_feedback:
                self._emit(FeedbackRestored(lost_for))
            self._ever_had_feedback = True
        failed = fb.failed_joint
        if failed is not None and failed != self._failed_joint:
            self._fault_hold()
            self._emit(JointFailure(p.JOINT_NAMES[failed], fb.exo_state))
        self._failed_joint = failed
        blocked = fb.exo_state == p.ExoState.ALL_JOINTS_BLOCKED
        if blocked and not self._blocked:
            self._fault_hold()
            self._emit(AllJointsBlocked(fb.exo_state))
        self._blocked = blocked
        if fb.battery_v < self.config.battery_low_v and not self._battery_low:
            self._battery_low = True
            self._emit(BatteryLow(fb.battery_v))
        elif fb.battery_v > self.config.battery_low_v + 0.3:
            self._battery_low = False

    def _check_loss(self, now: float) -> None:
        cfg = self.config
        if not self._lost:
            assert self._latest is not None
            silent = now - self._latest.timestamp_s
            if silent > cfg.feedback_timeout_s:
                self._lost = True
                self._lost_since_s = self._latest.timestamp_s
                self.stats.feedback_losses += 1
                self._fault_hold()
                self._emit(FeedbackLost(silent))
        if self._lost and now - self._last_resend_s >= cfg.recovery_resend_period_s:
            self._last_resend_s = now
            self.stats.recovery_resends += self._ever_had_feedback
            self._send_link_setup()

    # -- teardown ----------------------------------------------------------------------

    @property
    def latest_feedback(self) -> p.Feedback | None:
        return self._latest

    def close(self, *, hold: bool = True) -> None:
        """Leave the H3 holding (never limp) and release the bus."""
        if hold and self.mode is not DriveMode.DISABLED:
            self.hold()
        with contextlib.suppress(can.CanError, OSError):
            self._bus.shutdown()


def setpoints_frame_for(q_deg: Sequence[int]) -> can.Message:
    """A ready ``can.Message`` for frame 72 (tests and benchmarks)."""
    f = p.encode_position_setpoint(q_deg)
    return can.Message(arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False)
