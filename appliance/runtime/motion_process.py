"""The motion process: the 100 Hz loop between the intent socket, the e-stop and the H3.

One loop thread owns the ``MotionController`` (it is not thread-safe). Each cycle, clocked by
the H3's status burst through ``H3Driver.wait_cycle`` (local timer when bursts stop):

1. driver events: feedback lost, joint failure, bus error, interface down -> hold + latched
   ``controller.fault`` (motion only after an explicit reset; the driver recovers the bus);
2. queued datagrams: heartbeats, intents (via ``handle_intent``, results to LEDs and log),
   resets (never start motion);
3. voice heartbeat: silent too long while walking -> ``controlled_stop`` to standing;
4. ``controller.step(measured)`` -> ``tick.q_cmd_deg`` on the bus, or hold when ``tick.hold``;
5. after the frame is out: outcomes to the voice process (what the wearer hears), run log,
   LEDs, watchdog, young-generation GC.

The e-stop does not wait for step 4: the button's callback thread sends the hold frame itself
through the driver's lock-protected ``hold()`` (which wins over any setpoint still in flight)
and latches; the loop then faults the controller. Intents are refused until a reset, and a
reset re-infers the posture and holds it.
"""

from __future__ import annotations

import gc
import logging
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from appliance.can.h3_driver import (
    FAULT_EVENTS,
    AllJointsBlocked,
    BatteryLow,
    BusError,
    DriveMode,
    DriverEvent,
    FeedbackLost,
    FeedbackRestored,
    H3Driver,
    InterfaceDown,
    InterfaceUp,
    JointFailure,
    SetpointRefused,
    StartupError,
)
from appliance.feedback.feedback_socket import OutcomeSender
from appliance.feedback.outcomes import SAFETY_OUTCOMES, intent_outcome, reset_outcome
from appliance.motion.config import MotionConfig
from appliance.motion.controller import IntentResult, MotionController, Tick
from appliance.panel.status_leds import PanelStatus, StatusLeds
from appliance.runtime.config import RuntimeConfig
from appliance.runtime.intent_protocol import Message
from appliance.runtime.intent_socket import IntentServer
from appliance.runtime.realtime import collect_young, enter_realtime, freeze_garbage
from appliance.runtime.run_log import RunLogWriter
from appliance.runtime.sd_notify import SystemdNotifier

log = logging.getLogger(__name__)

WALKING_STATES = ("initiation", "walk", "completion")
#: A tick whose work (cycle start -> frame sent) takes longer than this is an overrun: the
#: next burst is due in less than half a period.
OVERRUN_FRACTION = 0.5
#: Loop timing samples kept for statistics (one minute).
TIMING_SAMPLES = 6000


def describe_event(event: DriverEvent) -> str:
    if isinstance(event, FeedbackLost):
        return f"H3 feedback lost ({event.silent_s * 1e3:.0f} ms without a status burst)"
    if isinstance(event, JointFailure):
        return f"H3 reports a failure of joint {event.joint} (state {event.exo_state})"
    if isinstance(event, AllJointsBlocked):
        return "H3 reports all joints blocked"
    if isinstance(event, BusError):
        return f"CAN bus error on {event.operation}: {event.detail}"
    if isinstance(event, InterfaceDown):
        return f"CAN interface down: {event.detail}"
    if isinstance(event, SetpointRefused):
        return f"setpoint refused by the driver: {event.detail}"
    if isinstance(event, FeedbackRestored):
        return f"H3 feedback back after {event.lost_for_s:.2f} s"
    if isinstance(event, InterfaceUp):
        return f"CAN interface back after {event.down_for_s:.2f} s"
    if isinstance(event, BatteryLow):
        return f"H3 battery low: {event.battery_v:.1f} V"
    return str(event)


@dataclass
class IntentRecord:
    """What became of one intent (the demo's report and the latency benchmark use these)."""

    intent: str
    source: str
    confidence: float
    sent_s: float  # sender's CLOCK_MONOTONIC stamp
    received_s: float  # loop picked it up (monotonic)
    accepted: bool
    reason: str
    state_before: str
    first_frame_s: float | None = None  # first bus frame computed with it applied


@dataclass
class LoopStats:
    ticks: int = 0
    overruns: int = 0
    burst_ticks: int = 0
    timer_ticks: int = 0
    faults: int = 0
    estop_presses: int = 0
    #: cycle start -> frame sent, seconds (ring buffer)
    work_s: np.ndarray = field(default_factory=lambda: np.zeros(TIMING_SAMPLES))
    #: status-burst receipt -> frame sent (burst-clocked ticks only), seconds
    response_s: np.ndarray = field(default_factory=lambda: np.zeros(TIMING_SAMPLES))
    n_response: int = 0
    max_work_s: float = 0.0
    estop_hold_latency_s: list[float] = field(default_factory=list)
    events: Counter[str] = field(default_factory=Counter)

    def percentiles(self, which: str = "response") -> dict[str, float]:
        if which == "response":
            n = min(self.n_response, TIMING_SAMPLES)
            data = self.response_s[:n]
        else:
            n = min(self.ticks, TIMING_SAMPLES)
            data = self.work_s[:n]
        if n == 0:
            return {}
        return {"p50": float(np.percentile(data, 50)), "p99": float(np.percentile(data, 99)),
                "max": float(np.max(data)), "n": float(n)}


class MotionProcess:
    """Everything the loop needs, injected so the demo, tests and HIL build it their way."""

    def __init__(self, motion_config: MotionConfig, runtime_config: RuntimeConfig,
                 driver: H3Driver, server: IntentServer, *, leds: StatusLeds | None = None,
                 run_log: RunLogWriter | None = None, notifier: SystemdNotifier | None = None,
                 estop_pressed: Callable[[], bool] | None = None,
                 realtime: bool = True, feedback: OutcomeSender | None = None) -> None:
        self.motion_config = motion_config
        self.config = runtime_config
        self.driver = driver
        self.server = server
        self.leds = leds
        self.run_log = run_log
        self.notifier = notifier or SystemdNotifier(address="")
        self.feedback = feedback
        #: (outcome, decision time) waiting for the tick's frame to be out; appended from
        #: any thread (deque appends are atomic), sent only by the loop after the frame.
        self._outcomes: deque[tuple[str, float]] = deque(maxlen=32)
        self._estop_is_pressed = estop_pressed or (lambda: False)
        self._realtime = realtime
        self.controller: MotionController | None = None
        self.stats = LoopStats()
        self.intents: list[IntentRecord] = []
        self.timeline: list[tuple[float, str]] = []  # (monotonic s, state) on every change
        self._estop_latched = threading.Event()
        self._reset_requested = threading.Event()
        self._stop = threading.Event()
        self._started = threading.Event()
        self._last_voice_s: float | None = None
        self._voice_lost = False
        self._pending_first_frame: list[IntentRecord] = []
        self._last_state = ""
        self._t0 = time.monotonic()
        self.last_tick: Tick | None = None
        self.tick_listeners: list[Callable[[Tick, float], None]] = []

    # -- thread-safe entry points ------------------------------------------------------------
    def estop_pressed(self) -> None:
        """E-stop button callback (any thread): hold on the bus now, then latch."""
        t_press = time.perf_counter()
        self._estop_latched.set()
        self.driver.hold()  # lock-protected; once out, no setpoint can follow it
        self.stats.estop_hold_latency_s.append(time.perf_counter() - t_press)
        self.stats.estop_presses += 1
        self._announce(SAFETY_OUTCOMES["estop"])
        if self.leds is not None:
            self.leds.set_estop(True)
        log.warning("E-STOP pressed: hold sent; intents refused until reset")

    def reset_requested(self) -> None:
        """Long press of the e-stop button (any thread); carried out by the loop."""
        self._reset_requested.set()

    def stop(self) -> None:
        self._stop.set()

    @property
    def estop_latched(self) -> bool:
        return self._estop_latched.is_set()

    def wait_started(self, timeout_s: float) -> bool:
        return self._started.wait(timeout_s)

    # -- helpers --------------------------------------------------------------------------
    def _t(self) -> float:
        return time.monotonic() - self._t0

    def _event(self, kind: str, text: str, level: int = logging.INFO) -> None:
        self.stats.events[kind] += 1
        log.log(level, "%s: %s", kind, text)
        if self.run_log is not None:
            self.run_log.event(self._t(), kind, text)

    def _announce(self, outcome: str, decided_s: float | None = None) -> None:
        """Queue an outcome for the wearer's headset (sent after this tick's frame)."""
        if self.feedback is not None:
            self._outcomes.append((outcome, time.monotonic() if decided_s is None
                                   else decided_s))

    def _send_outcomes(self) -> None:
        feedback = self.feedback
        while feedback is not None and self._outcomes:
            feedback.send(*self._outcomes.popleft())  # non-blocking, never raises

    def _fault(self, reason: str, outcome: str | None = SAFETY_OUTCOMES["fault"]) -> None:
        assert self.controller is not None
        self.driver.hold()
        if not (self.controller.latched and self.controller.state == "held"):
            self.stats.faults += 1
            self._event("fault", reason, logging.WARNING)
            if outcome is not None:
                self._announce(outcome)
        self.controller.fault(reason)

    def _voice_alive(self, now: float) -> bool:
        return (self._last_voice_s is not None
                and now - self._last_voice_s <= self.config.heartbeat_timeout_s)

    # -- start-up ---------------------------------------------------------------------------
    def start(self) -> MotionController:
        """Start-up sequence through the driver (hold first); infer posture and hold it.

        The controller is built between the driver's posture reading and enabling position
        control (building it takes ~20 ms); position control is enabled right after a fresh
        burst, from the measured angles, so the first setpoint is where the joints are.
        """
        fb = self.driver.start(enable_position=False)
        controller = MotionController(self.motion_config, np.array(fb.angles_deg))
        deadline = time.monotonic() + 1.0
        while True:  # one clean, fresh cycle before enabling (start-up events are logged)
            cycle = self.driver.wait_cycle()
            for event in cycle.events:
                self._event(type(event).__name__, describe_event(event), logging.INFO)
            if cycle.feedback is not None and cycle.feedback_ok:
                break
            if time.monotonic() > deadline:
                raise StartupError("no fresh status burst after reading the posture")
        if controller.state != "held" and not self.driver.enable_position_control():
            raise StartupError("position control refused (see log); holding")
        self.controller = controller
        self._event("start", f"measured posture {np.round(fb.angles_deg, 1).tolist()} -> "
                    f"{controller.state}; holding")
        if self._estop_is_pressed():
            self._estop_latched.set()
            self._event("estop", "e-stop actuated at start: latched", logging.WARNING)
        return controller

    # -- per-message handling ------------------------------------------------------------------
    def _handle_message(self, msg: Message, now: float) -> None:
        if msg.source == "voice":
            self._last_voice_s = now
            if self._voice_lost:
                self._voice_lost = False
                self._event("voice_back", "voice process heard from again")
        if msg.type == "heartbeat":
            return
        if msg.type == "reset":
            self._do_reset(f"reset message from {msg.source}")
            return
        assert msg.intent is not None and msg.confidence is not None
        self._do_intent(msg, now)

    def _do_intent(self, msg: Message, now: float) -> None:
        controller = self.controller
        assert controller is not None and msg.intent is not None
        before = controller.state
        if self._estop_latched.is_set():
            result = IntentResult(False, "e-stop latched: long-press the button or "
                                  "`exovoice reset` first", "estop")
        elif (msg.intent == "walk" and self.config.walk_requires_voice_heartbeat
              and not self._voice_alive(now)):
            result = IntentResult(False, "no voice heartbeat: the wearer could not say stop",
                                  "no_voice")
        else:
            result = controller.handle_intent(msg.intent)
            # Leaving an unlatched hold (posture was unknown) by an explicit command.
            leaving_hold = (result.accepted and controller.state != "held"
                            and self.driver.mode is not DriveMode.POSITION)
            if leaving_hold and not self.driver.enable_position_control():
                self._fault("position control refused by the driver")
                result = IntentResult(False, "the exoskeleton refused position control",
                                      "exo_refused")
        record = IntentRecord(msg.intent, msg.source, float(msg.confidence or 0.0), msg.t, now,
                              result.accepted, result.reason, before)
        self.intents.append(record)
        self._announce(intent_outcome(msg.intent, result.accepted, result.code), now)
        if result.accepted:
            self._pending_first_frame.append(record)
            self._event("accepted", f"{msg.intent} from {msg.source} in {before}")
            if self.leds is not None:
                self.leds.command_accepted()
        else:
            self._event("refused", f"{msg.intent} from {msg.source} in {before}: "
                        f"{result.reason}", logging.WARNING)
            if self.leds is not None:
                self.leds.command_refused()

    def _do_reset(self, why: str) -> IntentResult:
        controller = self.controller
        assert controller is not None
        if self._estop_is_pressed():
            result = IntentResult(False, "the e-stop is still actuated")
        elif self.driver.latest_feedback is None or not self._feedback_ok:
            result = IntentResult(False, "no feedback from the exoskeleton")
        else:
            self._estop_latched.clear()
            if self.leds is not None:
                self.leds.set_estop(False)
            result = (controller.reset() if controller.state == "held"
                      else IntentResult(True, f"nothing latched (state {controller.state})"))
            if controller.state in ("sit", "stand") and self.driver.mode is not (
                    DriveMode.POSITION) and not self.driver.enable_position_control():
                self._fault("position control refused after reset")
                result = IntentResult(False, "the exoskeleton refused position control")
        self._announce(reset_outcome(result.accepted))
        self._event("reset" if result.accepted else "reset_refused",
                    f"{why}: {result.as_text()} (state {controller.state})",
                    logging.INFO if result.accepted else logging.WARNING)
        if self.leds is not None:
            (self.leds.command_accepted if result.accepted else self.leds.command_refused)()
        return result

    # -- the loop ---------------------------------------------------------------------------
    def run(self) -> None:
        """Start up (retrying while holding) and run the loop until ``stop()``."""
        if self._realtime:
            enter_realtime(self.config.realtime_priority, self.config.lock_memory)
            # The full collection (tens of ms with a large heap) happens before start-up,
            # never between reading the posture and the first tick.
            freeze_garbage()
        while self.controller is None and not self._stop.is_set():
            try:
                self.start()
            except StartupError as exc:
                self._event("startup_failed", f"{exc}; retrying", logging.ERROR)
                self.notifier.watchdog()
                if self.leds is not None:
                    self.leds.show(PanelStatus(fault=True))
                self._stop.wait(1.0)
        if self.controller is None:
            return
        if self._realtime:
            gc.freeze()  # what start-up allocated, without another collection
        self.notifier.ready(f"holding, state {self.controller.state}")
        self._started.set()
        try:
            self._loop()
        finally:
            self.driver.hold()
            self.notifier.stopping()
            self._event("stop", f"motion process stopping in {self.controller.state}; hold sent")

    _feedback_ok = True

    def _loop(self) -> None:
        controller = self.controller
        assert controller is not None
        cfg = self.config
        period = self.motion_config.control_period_s
        overrun_budget = OVERRUN_FRACTION * period
        next_watchdog = next_status = 0.0
        last_overrun_log = -1e9
        overruns_unlogged = 0
        zeros = np.zeros(6)
        while not self._stop.is_set():
            cycle = self.driver.wait_cycle()
            now = time.monotonic()
            t_work0 = time.perf_counter()
            self._feedback_ok = cycle.feedback_ok
            stats = self.stats
            if cycle.clocked_by_burst:
                stats.burst_ticks += 1
            else:
                stats.timer_ticks += 1

            for event in cycle.events:
                if isinstance(event, FAULT_EVENTS):
                    self._fault(describe_event(event), SAFETY_OUTCOMES[
                        "feedback_lost" if isinstance(event, FeedbackLost) else "fault"])
                else:
                    self._event(type(event).__name__, describe_event(event))

            if self._estop_latched.is_set() and not (controller.latched
                                                     and controller.state == "held"):
                self._event("estop", "e-stop latched: holding until reset", logging.WARNING)
                self._fault("e-stop pressed", None)  # announced by the button's callback
            if self._reset_requested.is_set():
                self._reset_requested.clear()
                self._do_reset("long press of the e-stop button")

            for msg in self.server.receive(now):
                self._handle_message(msg, now)

            if (controller.state in ("initiation", "walk")
                    and not self._voice_alive(now) and not self._voice_lost):
                silent = (float("inf") if self._last_voice_s is None
                          else now - self._last_voice_s)
                self._voice_lost = True
                result = controller.controlled_stop(
                    f"voice process silent for {silent:.1f} s (> {cfg.heartbeat_timeout_s:g} s)")
                self._event("voice_lost", f"voice heartbeat lost while walking: controlled "
                            f"stop to standing ({result.as_text()})", logging.WARNING)
                self._announce(SAFETY_OUTCOMES["voice_lost"])

            fb = cycle.latest_feedback
            if fb is not None:
                q_meas, v_meas = fb.angles_deg, fb.velocities_deg_s
            else:  # never had feedback: step holds on the last command
                q_meas, v_meas = controller.limiter.previous_deg, zeros
            tick = controller.step(q_meas, v_meas)
            if tick.hold or self._estop_latched.is_set():
                self.driver.hold()
            else:
                self.driver.send_setpoints(tick.q_cmd_deg)
            t_sent = time.perf_counter()
            # ---- frame is out: everything below is outside the critical part ----
            sent_mono = time.monotonic()
            work = t_sent - t_work0
            i = stats.ticks % TIMING_SAMPLES
            stats.work_s[i] = work
            if cycle.clocked_by_burst and cycle.feedback is not None:
                stats.response_s[stats.n_response % TIMING_SAMPLES] = (
                    sent_mono - cycle.feedback.timestamp_s)
                stats.n_response += 1
            stats.max_work_s = max(stats.max_work_s, work)
            stats.ticks += 1
            if work > overrun_budget:
                stats.overruns += 1
                overruns_unlogged += 1
                if now - last_overrun_log >= 10.0:
                    log.warning("loop overrun: tick took %.1f ms (> %.1f ms); %d overrun(s) "
                                "since the last report, %d in all", work * 1e3,
                                overrun_budget * 1e3, overruns_unlogged, stats.overruns)
                    last_overrun_log = now
                    overruns_unlogged = 0
            for record in self._pending_first_frame:
                record.first_frame_s = sent_mono
            self._pending_first_frame.clear()
            if self._outcomes:
                self._send_outcomes()
            self.last_tick = tick
            if tick.state != self._last_state:
                self._last_state = tick.state
                self.timeline.append((now, tick.state))
                self._event("state", tick.state)
            if self.run_log is not None:
                self.run_log.tick(self._t(), tick.state, tick.hold, tick.q_cmd_deg, q_meas,
                                  tick.omega, tick.r)
            if self.leds is not None:
                estop = self._estop_latched.is_set()
                fault = controller.latched or self._voice_lost or (
                    tick.state == "held" and not estop)
                self.leds.show(PanelStatus(
                    ready=not estop and not fault and cycle.feedback_ok,
                    walking=tick.state in WALKING_STATES, fault=fault, estop=estop))
            for listener in self.tick_listeners:
                listener(tick, sent_mono)
            if now >= next_watchdog:
                self.notifier.watchdog()
                next_watchdog = now + self.notifier.watchdog_period_s
            if now >= next_status:
                self.notifier.status(f"state {tick.state}, ticks {stats.ticks}, overruns "
                                     f"{stats.overruns}, faults {stats.faults}")
                next_status = now + 1.0
            if self._realtime and stats.ticks % cfg.gc_every_ticks == 0:
                collect_young()
