"""Builds a running motion process from the appliance configuration: bus and H3 driver,
intent socket, GPIO panel, run log and watchdog, with one teardown that leaves the H3
holding. Shared by ``exovoice motion``, ``exovoice demo``, the tests and the benchmarks so
they all exercise the same wiring.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import threading
from dataclasses import dataclass, field
from pathlib import Path

import can

from appliance.can.config import CanConfig, load_can_config
from appliance.can.h3_driver import H3Driver, H3DriverConfig, open_bus
from appliance.condition_log import ConditionLog, quiet_library_retries
from appliance.feedback.config import FeedbackConfig, load_feedback_table
from appliance.feedback.feedback_socket import OutcomeSender
from appliance.motion.config import MotionConfig, load_motion_config
from appliance.panel.config import GpioConfig, load_gpio_config
from appliance.panel.estop_button import EStopButton
from appliance.panel.pin_factory import ensure_pin_factory
from appliance.panel.status_leds import StatusLeds
from appliance.runtime.config import RuntimeConfig, load_runtime_config
from appliance.runtime.intent_socket import IntentServer
from appliance.runtime.motion_process import MotionProcess
from appliance.runtime.run_log import RunLogWriter
from appliance.runtime.sd_notify import SystemdNotifier

log = logging.getLogger(__name__)


@dataclass
class AppConfig:
    motion: MotionConfig
    runtime: RuntimeConfig
    can: CanConfig
    gpio: GpioConfig
    feedback: FeedbackConfig = field(default_factory=FeedbackConfig)

    @classmethod
    def load(cls, path: str | Path | None) -> AppConfig:
        return cls(load_motion_config(path), load_runtime_config(path), load_can_config(path),
                   load_gpio_config(path), load_feedback_table(path))


@dataclass
class MotionRuntime:
    """A motion process and what it owns; ``close()`` tears it down, H3 left holding."""

    process: MotionProcess
    driver: H3Driver
    server: IntentServer
    leds: StatusLeds | None
    button: EStopButton | None
    run_log: RunLogWriter | None
    feedback: OutcomeSender | None = None
    thread: threading.Thread | None = None
    _closed: bool = field(default=False, repr=False)

    def start_thread(self) -> threading.Thread:
        self.thread = threading.Thread(target=self.process.run, name="motion-loop",
                                       daemon=True)
        self.thread.start()
        return self.thread

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.process.stop()
        if self.thread is not None:
            self.thread.join(timeout=3.0)
        if self.button is not None:
            self.button.close()
        if self.leds is not None:
            self.leds.close()
        self.driver.close(hold=True)
        self.server.close()
        if self.feedback is not None:
            self.feedback.close()
        if self.run_log is not None:
            self.run_log.close()

    def __enter__(self) -> MotionRuntime:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def wait_for_bus(interface: str, channel: str, retry_period_s: float,
                 notifier: SystemdNotifier | None, should_stop: threading.Event
                 ) -> can.BusABC | None:
    """Open the CAN interface, waiting for it if it is not there (yet).

    On the appliance the HAT's interface can be missing at boot (overlay not loaded, link not
    up) or a USB adapter unplugged. Exiting would make systemd restart the service in a loop;
    instead the process reports READY with a status line, keeps the watchdog fed and retries.
    Nothing can move meanwhile: there is no bus to send on. Returns None if asked to stop.
    """
    quiet_library_retries()  # python-can would log an ERROR on every attempt
    missing = ConditionLog(log, f"CAN interface {channel} ({interface}) not available, no "
                           f"motion possible (retrying every {retry_period_s:g} s)")
    # python-can imports an interface's module on the first Bus(); under the boot test's
    # emulated CPU that took longer than the 2 s watchdog that READY starts. Before READY.
    with contextlib.suppress(ImportError):
        importlib.import_module(f"can.interfaces.{interface}")
    if notifier is not None:
        notifier.ready(f"waiting for CAN interface {channel}")
    while not should_stop.is_set():
        if notifier is not None:
            notifier.watchdog()  # before each attempt too: the process is alive
        try:
            bus = open_bus(interface, channel)
            missing.cleared("interface open")
            return bus
        except (OSError, can.CanError) as exc:
            missing.failing(exc)
        if notifier is not None:
            notifier.watchdog()
            notifier.status(f"waiting for CAN interface {channel}")
        should_stop.wait(retry_period_s)
    return None


def build_motion_runtime(config: AppConfig, *, interface: str | None = None,
                         channel: str | None = None, socket_path: Path | None = None,
                         run_log_path: Path | None = None, use_gpio: bool | None = None,
                         realtime: bool = True, notifier: SystemdNotifier | None = None,
                         bus: can.BusABC | None = None,
                         feedback_socket_path: Path | None = None) -> MotionRuntime:
    """Open everything; on any failure close what was opened (H3 left holding)."""
    rt = config.runtime
    iface = interface or config.can.interface
    chan = channel or config.can.channel
    with contextlib.ExitStack() as undo:
        if bus is None:
            bus = open_bus(iface, chan)
        undo.callback(bus.shutdown)
        driver_cfg = H3DriverConfig.from_configs(
            config.can, config.motion.limits.min_angle_deg, config.motion.limits.max_angle_deg,
            control_period_s=config.motion.control_period_s,
            feedback_timeout_s=rt.feedback_timeout_s, bus_retry_period_s=rt.bus_retry_period_s)
        driver = H3Driver(bus, driver_cfg, bus_factory=lambda: open_bus(iface, chan))
        server = IntentServer(socket_path or rt.socket_path, group=rt.socket_group,
                              max_message_bytes=rt.max_message_bytes,
                              max_intent_age_s=rt.max_intent_age_s,
                              min_confidence=rt.min_intent_confidence)
        undo.callback(server.close)
        gpio_on = config.gpio.enabled if use_gpio is None else use_gpio
        leds: StatusLeds | None = None
        if gpio_on:
            ensure_pin_factory()  # PanelUnavailable: one line saying how to run without it
            leds = StatusLeds(config.gpio)
            undo.callback(leds.close)
        run_log = None
        log_path = run_log_path or rt.run_log_path
        if log_path is not None:
            run_log = RunLogWriter(log_path, max_bytes=rt.run_log_max_bytes,
                                   backups=rt.run_log_backups,
                                   flush_period_s=rt.run_log_flush_period_s)
            undo.callback(run_log.close)
        feedback = None
        if config.feedback.enabled:
            feedback = OutcomeSender(feedback_socket_path or config.feedback.socket_path)
            undo.callback(feedback.close)
        holder: dict[str, EStopButton] = {}
        process = MotionProcess(
            config.motion, rt, driver, server, leds=leds, run_log=run_log, notifier=notifier,
            estop_pressed=lambda: holder["button"].is_pressed if "button" in holder else False,
            realtime=realtime, feedback=feedback)
        button = None
        if gpio_on:
            button = EStopButton(config.gpio, process.estop_pressed, process.reset_requested)
            holder["button"] = button
        undo.pop_all()
    return MotionRuntime(process, driver, server, leds, button, run_log, feedback)
