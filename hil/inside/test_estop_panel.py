"""The GPIO e-stop on SocketCAN: button press -> hold frames on vcan within one cycle.

The VM has no GPIO chip (the Debian kernel ships neither gpio-sim nor gpio-mockup, and QEMU's
x86 machines emulate no GPIO controller the kernel drives), so the panel runs on gpiozero's
own ``MockFactory``, the same pins the host tests drive. Everything else is real and the one
the appliance runs: the motion runtime that ``exovoice motion`` builds
(``build_motion_runtime``, SCHED_FIFO loop, python-can's socketcan interface) on a private
vcan, ``exovoice sim-exo`` as its own process on the other end, intents and heartbeats over
the real intent socket, and ``candump`` recording the wire with kernel timestamps. The motion
runtime has to live in the test's process so the test can press the mock button; that is
the only difference from the ``motion`` subprocess of ``test_motion_process.py``.
"""

from __future__ import annotations

import contextlib
import statistics
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from hil.inside import simctl
from hil.inside.processes import START_TIMEOUT_S, ExovoiceProcess, wait_for
from hil.inside.rig import Rig
from hil.inside.wire import (
    CONTROL_TYPE,
    HOLD,
    LIMP,
    POSITION_SETPOINT,
    Candump,
    WireFrame,
)

CYCLE_MS = 10.0  # the bound: hold frames within one 10 ms cycle of the press
Measured = Callable[[str, float, str], None]


def is_hold(frame: WireFrame) -> bool:
    return frame.can_id == CONTROL_TYPE and tuple(frame.data) == (HOLD,) * 6


@dataclass
class PanelRig:
    channel: str
    dump: Candump
    sim: ExovoiceProcess
    runtime: Any  # appliance.runtime.assembly.MotionRuntime (imported inside the VM only)
    pins: Any  # gpiozero.pins.mock.MockFactory
    estop_pin: int
    socket_path: Path
    control: Path
    _hb_stop: threading.Event

    def sim_angles(self) -> list[float]:
        return [float(a) for a in simctl.status(self.control)["angle_deg"]]

    @property
    def process(self) -> Any:
        return self.runtime.process

    def state(self) -> str:
        controller = self.process.controller
        return "" if controller is None else str(controller.state)

    def wait_state(self, state: str, timeout_s: float = 60.0) -> None:
        wait_for(lambda: self.state() == state, timeout_s, f"motion state {state!r}",
                 poll_s=0.1, watch=[self.sim])

    def send(self, kind: str) -> None:
        from appliance.runtime.intent_socket import IntentSender

        with IntentSender(self.socket_path, source="caregiver") as sender:
            if kind == "reset":
                sender.send_control("reset")
            else:
                sender.send_intent(kind, confidence=1.0)

    def press(self) -> float:
        """Press the e-stop; returns the press time on the clock candump stamps with."""
        pin = self.pins.pin(self.estop_pin)
        t_press = time.time()
        pin.drive_low()  # normally open to GND, pull-up: pressed = low
        return t_press

    def release(self) -> None:
        self.pins.pin(self.estop_pin).drive_high()

    def hold_latency_ms(self, t_press: float, start: int) -> float:
        frame = wait_for(lambda: next((f for f in self.dump.frames()[start:]
                                       if is_hold(f) and f.t_s >= t_press), None),
                         10.0, "a hold frame after the press", watch=[self.sim])
        return (frame.t_s - t_press) * 1e3

    def reset_and_wait(self) -> None:
        self.release()
        time.sleep(0.1)
        self.send("reset")
        wait_for(lambda: not self.process.estop_latched, 30.0, "the e-stop reset",
                 poll_s=0.1, watch=[self.sim])


@pytest.fixture(scope="module")
def panel(tmp_path_factory: pytest.TempPathFactory) -> Iterator[PanelRig]:
    from gpiozero import Device
    from gpiozero.pins.mock import MockFactory

    from appliance.runtime.assembly import AppConfig, build_motion_runtime
    from appliance.runtime.intent_socket import IntentSender

    bench = Rig(tmp_path_factory.mktemp("panel"))  # vcan, candump, sim-exo; no motion process
    old_factory = Device.pin_factory
    runtime = None
    hb_stop = threading.Event()
    try:
        bench.start_simulator("stand", gpio__enabled=True)
        assert bench.dump is not None and bench.sim is not None
        channel, config_path = bench.channel, bench.config_path
        Device.pin_factory = MockFactory()
        config = AppConfig.load(config_path)
        runtime = build_motion_runtime(config, interface="socketcan", channel=channel,
                                       use_gpio=True, realtime=True)
        runtime.start_thread()
        assert runtime.process.wait_started(START_TIMEOUT_S), "motion runtime did not start"
        socket_path = Path(config.runtime.socket_path)

        delivered = threading.Event()

        def heartbeats() -> None:  # the voice process's heartbeat, so "walk" is allowed
            with IntentSender(socket_path, source="voice") as voice:
                while True:
                    with contextlib.suppress(OSError):
                        voice.send_control("heartbeat")
                        delivered.set()
                    if hb_stop.wait(config.runtime.heartbeat_period_s):
                        return

        threading.Thread(target=heartbeats, daemon=True, name="heartbeat").start()
        assert delivered.wait(60.0), "no heartbeat could be delivered"
        time.sleep(1.0)  # a few loop cycles to read it
        rig = PanelRig(channel, bench.dump, bench.sim, runtime, Device.pin_factory,
                       config.gpio.estop_pin, socket_path, bench.control, hb_stop)
        rig.wait_state("stand", 120.0)  # inferred from the simulator's measured angles
        yield rig
    finally:
        hb_stop.set()
        if runtime is not None:
            runtime.close()
        Device.pin_factory = old_factory
        bench.close()


def test_estop_mid_walk_holds_on_the_wire_within_one_cycle(panel: PanelRig,
                                                           measured: Measured) -> None:
    panel.send("walk")
    panel.wait_state("walk", 120.0)
    time.sleep(1.0)  # well into the gait, joints moving
    start = len(panel.dump.frames())
    t_press = panel.press()
    latency_ms = panel.hold_latency_ms(t_press, start)
    measured("e-stop press mid-walk -> hold frame on vcan (VM)", latency_ms, "ms")
    assert latency_ms <= CYCLE_MS, f"hold {latency_ms:.1f} ms after the press"
    assert panel.process.estop_latched
    time.sleep(1.0)
    after = [f for f in panel.dump.frames()[start:] if f.t_s > t_press + CYCLE_MS / 1e3]
    assert not any(f.can_id == CONTROL_TYPE and LIMP in f.data for f in after), "went limp"
    moved = [f for f in after if f.can_id == CONTROL_TYPE and not is_hold(f)]
    assert moved == [], f"control type left hold while latched: {moved[:3]}"
    first_hold = next(f.t_s for f in panel.dump.frames()[start:]
                      if is_hold(f) and f.t_s >= t_press)
    late = [f for f in panel.dump.frames()[start:]
            if f.can_id == POSITION_SETPOINT and f.t_s > first_hold]
    assert late == [], f"setpoints after the hold while latched: {late[:3]}"


def test_latched_estop_refuses_intents_and_its_reset_never_moves(panel: PanelRig) -> None:
    assert panel.process.estop_latched, "runs after the mid-walk press"
    start = len(panel.dump.frames())
    panel.send("sit")
    panel.send("walk")
    time.sleep(1.5)
    frames = panel.dump.frames()[start:]
    assert not any(f.can_id == POSITION_SETPOINT for f in frames), (
        "setpoints sent while the e-stop is latched")
    assert panel.process.estop_latched
    held_angles = panel.sim_angles()
    panel.reset_and_wait()
    time.sleep(0.5)  # the latch clears before the controller's own reset has run
    state_after_reset = panel.state()
    reset_at = len(panel.dump.frames())
    time.sleep(2.0)
    after = panel.dump.frames()[reset_at:]
    points = [f.int8s for f in after if f.can_id == POSITION_SETPOINT]
    # Held, the command follows the measured angles: whole degrees, so +-1 of rounding.
    spread = [max(p[j] for p in points) - min(p[j] for p in points) for j in range(6)] \
        if points else [0] * 6
    assert max(spread) <= 1, f"the reset started a motion: setpoint spread {spread}"
    drift = max(abs(a - b) for a, b in zip(panel.sim_angles(), held_angles, strict=True))
    assert drift < 1.0, f"the joints moved {drift:.2f} deg after the reset"
    assert panel.state() == state_after_reset
    assert panel.state() not in {"initiation", "walk", "completion"}


def test_estop_latency_repeated_from_standing(panel: PanelRig, measured: Measured) -> None:
    if panel.state() != "stand":  # after a mid-walk stop the posture is neither: stand up
        panel.send("stand")
        panel.wait_state("stand", 120.0)
    latencies = []
    for _ in range(5):
        # Standing under position control, no hold frame lately: the hold after the press
        # can only come from the press, not from a loop that was holding anyway.
        assert panel.state() == "stand" and not panel.process.estop_latched
        time.sleep(0.2)
        recent = [f for f in panel.dump.frames() if is_hold(f) and f.t_s > time.time() - 0.1]
        assert recent == [], "hold frames were being sent before the press"
        start = len(panel.dump.frames())
        t_press = panel.press()
        latencies.append(panel.hold_latency_ms(t_press, start))
        panel.reset_and_wait()
        time.sleep(0.3)
    measured("e-stop press -> hold frame on vcan, 5 presses, median (VM)",
             statistics.median(latencies), "ms")
    measured("e-stop press -> hold frame on vcan, 5 presses, max (VM)", max(latencies), "ms")
    assert max(latencies) <= CYCLE_MS, f"latencies {latencies}"
