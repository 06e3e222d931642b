"""GPIO panel on gpiozero's own MockFactory: the e-stop button and the status LEDs."""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from gpiozero import Device
from gpiozero.pins.mock import MockFactory

from appliance.panel.config import GpioConfig, parse_gpio_config
from appliance.panel.estop_button import EStopButton
from appliance.panel.status_leds import PanelStatus, StatusLeds
from appliance.settings import ConfigError


@pytest.fixture
def factory() -> Iterator[MockFactory]:
    old = Device.pin_factory
    Device.pin_factory = MockFactory()
    yield Device.pin_factory
    Device.pin_factory.reset()
    Device.pin_factory = old


def _rising_edges(pin: object) -> int:
    states = [s.state for s in pin.states]  # type: ignore[attr-defined]
    return sum(1 for a, b in itertools.pairwise(states) if not a and b)


def test_default_pins_avoid_the_can_hat() -> None:
    cfg = parse_gpio_config(None)
    pins = {cfg.estop_pin, *cfg.led_pins().values()}
    assert len(pins) == 7
    assert not pins & {7, 8, 9, 10, 11, 25}
    assert cfg.estop_pin == 17


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"estop_pin": 10}, "gpio.estop_pin"),
        ({"led_fault_pin": 25}, "gpio.led_fault_pin"),
        ({"led_ready_pin": 17}, "gpio.led_ready_pin"),
        ({"led_walking_pin": 5}, "gpio.led_walking_pin"),
        ({"led_ready_pin": 40}, "gpio.led_ready_pin"),
        ({"estop_contact": "maybe"}, "gpio.estop_contact"),
        ({"estop_pin": 17.0}, "gpio.estop_pin"),
        ({"estop_pn": 17}, "gpio.estop_pn"),
    ],
)
def test_bad_pin_config_is_refused_with_its_key(table: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_gpio_config(table)
    assert info.value.key == key


def test_press_stops_at_once_and_bounces_are_ignored(factory: MockFactory) -> None:
    presses: list[float] = []
    resets: list[float] = []
    button = EStopButton(GpioConfig(), lambda: presses.append(time.monotonic()),
                         lambda: resets.append(time.monotonic()))
    pin = factory.pin(17)
    assert not button.is_pressed  # pull-up: idle high
    t0 = time.monotonic()
    pin.drive_low()
    assert presses and presses[0] - t0 < 0.005  # called from the edge, not from a poll
    assert button.is_pressed
    pin.drive_high()  # contact bounce within debounce_s
    pin.drive_low()
    pin.drive_high()
    assert len(presses) == 1
    assert resets == []  # a short press never resets
    time.sleep(0.05)
    pin.drive_low()
    pin.drive_high()
    assert len(presses) == 2
    button.close()


def test_long_press_resets_on_release_only(factory: MockFactory) -> None:
    cfg = GpioConfig(reset_hold_s=1.0)
    presses: list[int] = []
    resets: list[int] = []
    button = EStopButton(cfg, lambda: presses.append(1), lambda: resets.append(1))
    pin = factory.pin(17)
    pin.drive_low()
    time.sleep(1.1)
    assert resets == []  # still pressed: nothing resets while the stop is actuated
    pin.drive_high()
    assert presses == [1] and resets == [1]
    button.close()


def test_normally_closed_wiring_treats_an_open_contact_as_pressed(factory: MockFactory) -> None:
    cfg = GpioConfig(estop_contact="normally_closed")
    pin = factory.pin(17)
    presses: list[int] = []
    button = EStopButton(cfg, lambda: presses.append(1), lambda: None)
    pin.drive_low()  # contact closed at rest
    assert not button.is_pressed
    assert presses == []
    time.sleep(0.03)
    pin.drive_high()  # pressed, or the wire was cut
    assert presses == [1]
    assert button.is_pressed
    button.close()


def test_a_failing_press_handler_does_not_break_the_button(factory: MockFactory) -> None:
    def boom() -> None:
        raise RuntimeError("handler bug")

    button = EStopButton(GpioConfig(), boom, lambda: None)
    pin = factory.pin(17)
    pin.drive_low()
    assert button.press_count == 1
    pin.drive_high()
    time.sleep(0.03)
    pin.drive_low()
    assert button.press_count == 2
    button.close()


def test_led_patterns_are_distinct(factory: MockFactory) -> None:
    cfg = GpioConfig()
    leds = StatusLeds(cfg)
    pin = {name: factory.pin(number) for name, number in cfg.led_pins().items()}
    for p in pin.values():
        p.clear_states()
    leds.show(PanelStatus(ready=True, walking=True, fault=True, estop=True))
    leds.command_accepted()
    leds.command_refused()
    time.sleep(2.05)
    leds.show(PanelStatus())
    edges = {name: _rising_edges(p) for name, p in pin.items()}
    assert edges["ready"] == 1  # steady
    assert edges["command"] == 1  # one flash
    assert edges["refused"] == 3  # three flashes
    assert 2 <= edges["walking"] <= 3  # 0.5/0.5 over ~2 s
    assert 8 <= edges["fault"] <= 11  # 0.1/0.1 over ~2 s
    assert 4 <= edges["estop"] <= 5  # double flash each second
    time.sleep(0.15)
    assert not any(p.state for p in pin.values())
    leds.close()


def test_show_only_touches_leds_that_change(factory: MockFactory) -> None:
    cfg = GpioConfig()
    leds = StatusLeds(cfg)
    walking = factory.pin(cfg.led_walking_pin)
    leds.show(PanelStatus(ready=True, walking=True))
    time.sleep(0.2)
    for _ in range(200):  # every tick of 2 s of walking
        leds.show(PanelStatus(ready=True, walking=True))
    time.sleep(0.45)
    # An uninterrupted 0.5 s on / 0.5 s off: restarting blink every call would keep it on.
    assert _rising_edges(walking) == 1
    assert not walking.state
    leds.set_estop(True)
    assert leds.status == PanelStatus(ready=False, walking=True, estop=True)
    leds.close()


def test_motion_without_gpio_says_how_to_run_without_the_panel(tmp_path: Path) -> None:
    """A bench machine has no Pi GPIO: one line naming --no-gpio, not gpiozero's warnings."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "GPIOZERO_PIN_FACTORY"}
    proc = subprocess.run(
        [sys.executable, "-m", "appliance.cli", "motion", "--interface", "virtual",
         "--channel", "bench", "--socket", str(tmp_path / "s.sock"),
         "--run-log", str(tmp_path / "run.log")],
        capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "--no-gpio" in lines[0] and "GPIOZERO_PIN_FACTORY=mock" in lines[0]
    assert "PinFactoryFallback" not in proc.stderr
