"""A motion process wired to the CAN simulator over python-can's in-process virtual bus,
with gpiozero's MockFactory for the panel: the real parts, no hardware."""

from __future__ import annotations

import contextlib
import itertools
import threading
import time
from collections.abc import Callable
from pathlib import Path

import can
import numpy as np
from gpiozero import Device
from gpiozero.pins.mock import MockFactory

from appliance.can import h3_protocol as p
from appliance.can.h3_simulator import H3Simulator, simulator_from_config
from appliance.runtime.assembly import AppConfig, MotionRuntime, build_motion_runtime
from appliance.runtime.intent_socket import IntentSender
from appliance.runtime.realtime import try_thread_priority

_channels = itertools.count()


class BusRecorder:
    """Listens on the virtual bus and keeps (receive time, id, data) of host frames."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.frames: list[tuple[float, int, bytes]] = []
        self._stop = threading.Event()
        self._waiters: list[tuple[Callable[[int, bytes], bool], threading.Event, list[float]]]
        self._waiters = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True, name="bus-recorder")
        self._thread.start()

    def _run(self) -> None:
        try_thread_priority(70)
        while not self._stop.is_set():
            msg = self.bus.recv(timeout=0.05)
            if msg is None or msg.arbitration_id in p.FEEDBACK_IDS:
                continue
            now = time.perf_counter()
            data = bytes(msg.data)
            with self._lock:
                self.frames.append((now, msg.arbitration_id, data))
                for match, event, out in self._waiters:
                    if not event.is_set() and match(msg.arbitration_id, data):
                        out.append(now)
                        event.set()

    def expect(self, match: Callable[[int, bytes], bool]) -> tuple[threading.Event, list[float]]:
        """Arm a waiter before the action; event set (and time stored) on the first match."""
        event = threading.Event()
        out: list[float] = []
        with self._lock:
            self._waiters.append((match, event, out))
        return event, out

    def setpoints(self) -> np.ndarray:
        with self._lock:
            rows = [list(np.frombuffer(d, dtype=np.int8)) for _, i, d in self.frames
                    if i == p.ID_POSITION_SETPOINT]
        return np.array(rows, dtype=float).reshape(-1, 6)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.bus.shutdown()


def is_hold_frame(arbitration_id: int, data: bytes) -> bool:
    return arbitration_id == p.ID_CONTROL_TYPE and set(data) == {int(p.ControlType.STOPPED)}


#: This shared, loaded test host stalls whole processes for up to ~100 ms at times (seen with
#: a lone SCHED_FIFO thread sleeping 1 ms); with the real 30 ms feedback timeout such a stall
#: is a (correct) fault. Tests of behaviour use a longer timeout; the timing itself is
#: measured by benchmarks/runtime_bench.py and on vcan in the HIL VM.
TEST_FEEDBACK_TIMEOUT_S = 0.4


def tolerant_config() -> AppConfig:
    cfg = AppConfig.load(None)
    cfg.runtime = cfg.runtime.with_overrides(feedback_timeout_s=TEST_FEEDBACK_TIMEOUT_S)
    return cfg


class Rig:
    def __init__(self, tmp: Path, posture: str = "sit", *, config: AppConfig | None = None,
                 realtime: bool = True, feedback_socket_path: Path | None = None) -> None:
        self.old_factory = Device.pin_factory
        Device.pin_factory = MockFactory()
        self.pins = Device.pin_factory
        self.channel = f"rig{next(_channels)}-{time.monotonic_ns()}"
        self.config = config or tolerant_config()
        self.sim_bus = can.Bus(interface="virtual", channel=self.channel)
        self.sim: H3Simulator = simulator_from_config(self.sim_bus, posture)
        self._sim_stop = threading.Event()
        self._sim_thread = threading.Thread(target=self._run_sim, daemon=True, name="sim")
        self._sim_thread.start()
        self.recorder = BusRecorder(self.channel)
        self.socket_path = tmp / "intent.sock"
        self.run_log_path = tmp / "run.log"
        self.runtime: MotionRuntime = build_motion_runtime(
            self.config, interface="virtual", channel=self.channel,
            socket_path=self.socket_path, run_log_path=self.run_log_path, use_gpio=True,
            realtime=realtime,
            feedback_socket_path=feedback_socket_path or tmp / "feedback.sock")
        self.runtime.start_thread()
        if not self.runtime.process.wait_started(10.0):
            raise RuntimeError("motion process did not start")
        self.voice = IntentSender(self.socket_path, "voice")
        self._hb_stop = threading.Event()
        self._hb_thread: threading.Thread | None = None

    def _run_sim(self) -> None:
        try_thread_priority(85)  # it stands for separate hardware: never starved by us
        self.sim.run(self._sim_stop)

    @property
    def process(self):  # type: ignore[no-untyped-def]
        return self.runtime.process

    @property
    def state(self) -> str:
        c = self.runtime.process.controller
        assert c is not None
        return c.state

    def heartbeats(self, on: bool = True) -> None:
        if on and self._hb_thread is None:
            self._hb_stop.clear()
            hb = IntentSender(self.socket_path, "voice")

            def run() -> None:
                while not self._hb_stop.wait(self.config.runtime.heartbeat_period_s):
                    with contextlib.suppress(OSError):
                        hb.send_control("heartbeat")
                hb.close()

            self._hb_thread = threading.Thread(target=run, daemon=True, name="heartbeat")
            self._hb_thread.start()
            hb.send_control("heartbeat")
        elif not on and self._hb_thread is not None:
            self._hb_stop.set()
            self._hb_thread.join()
            self._hb_thread = None

    def say(self, intent: str) -> None:
        n = len(self.process.intents)
        self.voice.send_intent(intent, 0.9)
        self.wait_for(lambda: len(self.process.intents) > n, 1.0, f"{intent} not received")

    def wait_for(self, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                raise AssertionError(f"timeout: {what} (state {self.state})")
            time.sleep(0.01)

    def wait_state(self, state: str, timeout_s: float) -> None:
        self.wait_for(lambda: self.state == state, timeout_s, f"state {state}")

    def close(self) -> None:
        self.heartbeats(False)
        self.voice.close()
        self.runtime.close()
        self._sim_stop.set()
        self._sim_thread.join(timeout=2.0)
        self.recorder.close()
        self.sim_bus.shutdown()
        Device.pin_factory.reset()
        Device.pin_factory = self.old_factory
