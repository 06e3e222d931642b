"""The ``[gpio]`` table: which BCM pins the e-stop button and the six status LEDs use.

The MCP2515 CAN HAT owns SPI0 (GPIO 7-11) and its interrupt line (GPIO 25); a pin collision
there would silently break the CAN link or the button, so it is refused at load time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from appliance.settings import Section, load_toml

#: SPI0 (CE1, CE0, MISO, MOSI, SCLK) and the MCP2515 interrupt.
RESERVED_PINS = frozenset({7, 8, 9, 10, 11, 25})
LED_NAMES = ("ready", "command", "refused", "walking", "fault", "estop")
CONTACTS = ("normally_open", "normally_closed")


@dataclass(frozen=True)
class GpioConfig:
    """Validated ``[gpio]`` settings (BCM pin numbers, seconds)."""

    enabled: bool = True
    estop_pin: int = 17
    #: normally_open: the button shorts the pin to ground when pressed (pull-up, active low).
    #: normally_closed: the button opens when pressed, so a cut wire also reads as pressed
    #: (fail-safe wiring, recommended for a new build).
    estop_contact: str = "normally_open"
    #: Edges within this time after the first are ignored; the first edge acts at once.
    debounce_s: float = 0.02
    #: Holding the button this long is the reset action (a short press only stops).
    reset_hold_s: float = 3.0
    led_ready_pin: int = 5
    led_command_pin: int = 6
    led_refused_pin: int = 13
    led_walking_pin: int = 19
    led_fault_pin: int = 26
    led_estop_pin: int = 16

    def led_pins(self) -> dict[str, int]:
        return {name: getattr(self, f"led_{name}_pin") for name in LED_NAMES}


def parse_gpio_config(table: Any, source: str | None = None) -> GpioConfig:
    s = Section(table, "gpio", source)
    d = GpioConfig()

    def pin(name: str) -> int:
        value = s.integer(name, getattr(d, name), min_value=2, max_value=27)
        if value in RESERVED_PINS:
            raise s.error(name, f"GPIO {value} belongs to the CAN HAT (SPI0 7-11, interrupt 25)")
        return value

    cfg = GpioConfig(
        enabled=s.boolean("enabled", d.enabled),
        estop_pin=pin("estop_pin"),
        estop_contact=s.string("estop_contact", d.estop_contact, choices=CONTACTS),
        debounce_s=s.number("debounce_s", d.debounce_s, min_value=0.001, max_value=0.1),
        reset_hold_s=s.number("reset_hold_s", d.reset_hold_s, min_value=1.0, max_value=10.0),
        **{f"led_{n}_pin": pin(f"led_{n}_pin") for n in LED_NAMES},
    )
    used: dict[int, str] = {cfg.estop_pin: "estop_pin"}
    for name, number in cfg.led_pins().items():
        key = f"led_{name}_pin"
        if number in used:
            raise s.error(key, f"GPIO {number} is already used by gpio.{used[number]}")
        used[number] = key
    s.reject_unknown()
    return cfg


def load_gpio_config(path: str | Path | None = None) -> GpioConfig:
    from appliance.runtime.config import SHIPPED_CONFIG_PATH

    p = Path(path) if path is not None else SHIPPED_CONFIG_PATH
    return parse_gpio_config(load_toml(p).get("gpio"), str(p))
