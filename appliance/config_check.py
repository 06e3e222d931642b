"""``exovoice check-config FILE``: validate the whole appliance config before anything runs.

On the SD image the wearer's config is a file on the FAT boot partition that a clinician edits
on any computer, so it is untrusted input. exovoice-config.service runs this once per boot,
before the motion and voice processes; if it fails, neither starts (no setpoint ever reaches
the bus, the Exo-H3 keeps holding on its own), and ``--signal-fault`` (run by
exovoice-config-fault.service) blinks the fault LED and repeats the reason in the journal.

Every top-level table is parsed by its own subsystem's validator; a table nobody validates is
refused like an unknown key, because a misspelt ``[motoin]`` must not silently fall back to
defaults. Checks that span tables (GPIO pins shared with the CAN HAT) are done here.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from appliance.settings import ConfigError, load_toml

log = logging.getLogger("exovoice.config")


@dataclass(frozen=True)
class TableValidator:
    """Where a top-level table's validator lives: ``function(table, source)``, or with
    ``whole_file`` ``function(path)`` for loaders that resolve files next to the config."""

    module: str
    function: str
    whole_file: bool = False


#: Top-level table -> its validator. A subsystem that adds a table registers it here.
VALIDATORS: dict[str, TableValidator] = {
    "motion": TableValidator("appliance.motion.config", "load_motion_config", whole_file=True),
    "runtime": TableValidator("appliance.runtime.config", "parse_runtime_config"),
    "can": TableValidator("appliance.can.config", "parse_can_config"),
    "speech": TableValidator("appliance.speech.config", "parse_speech_config"),
    "gpio": TableValidator("appliance.panel.config", "parse_gpio_config"),
    "image": TableValidator("appliance.image_config", "parse_image_config"),
    "feedback": TableValidator("appliance.feedback.config", "check_feedback_config",
                               whole_file=True),
}

#: BCM GPIO of the fault LED when the [gpio] table cannot be read (docs/image.md wiring).
DEFAULT_FAULT_LED_GPIO = 26


@dataclass(frozen=True)
class CheckResult:
    ok: bool
    message: str
    parsed: dict[str, Any]


def _validator(table: str) -> Callable[..., Any] | None:
    v = VALIDATORS.get(table)
    if v is None:
        return None
    try:
        module = importlib.import_module(v.module)
    except ModuleNotFoundError as exc:
        if exc.name != v.module:
            raise
        return None
    fn = getattr(module, v.function, None)
    return fn if callable(fn) else None


def _gpio_pins(value: Any) -> dict[str, int]:
    """BCM pin numbers named in a parsed [gpio] config (any int field ending in _gpio/_pin)."""
    fields = getattr(value, "__dataclass_fields__", {})
    pins = {}
    for name in fields:
        pin = getattr(value, name)
        if (name.endswith(("_gpio", "_pin")) and isinstance(pin, int)
                and not isinstance(pin, bool)):
            pins[name] = pin
    return pins


def check_config(path: str | Path) -> CheckResult:
    """Validate every table of the file; never raises for bad content."""
    p = Path(path)
    try:
        data = load_toml(p)
        parsed: dict[str, Any] = {}
        for table in data:
            fn = _validator(table)
            if fn is None:
                raise ConfigError(table, "unknown table (typo?) or no validator in this build",
                                  str(p))
            whole = VALIDATORS[table].whole_file
            parsed[table] = fn(p) if whole else fn(data[table], str(p))
        for table in ("motion", "can", "image"):
            if table not in parsed and _validator(table) is not None:
                raise ConfigError(table, "required table is missing", str(p))
        _check_pins(parsed, str(p))
    except ConfigError as exc:
        return CheckResult(False, str(exc), {})
    except UnicodeDecodeError as exc:
        return CheckResult(False, f"{p}: not a UTF-8 text file (byte {exc.start})", {})
    except Exception as exc:  # a validator tripping over odd input: fail closed, say where
        log.exception("validator crashed on %s", p)
        return CheckResult(False, f"{p}: cannot be validated ({type(exc).__name__}: {exc})", {})
    return CheckResult(True, f"{p}: valid ({', '.join(sorted(parsed))})", parsed)


def _check_pins(parsed: dict[str, Any], source: str) -> None:
    image = parsed.get("image")
    gpio = parsed.get("gpio")
    if image is None or gpio is None:
        return
    hat = {pin: "the CAN HAT's SPI0" for pin in image.can_hat.gpio_used}
    hat[image.can_hat.interrupt_gpio] = "the CAN HAT's interrupt (image.can_hat.interrupt_gpio)"
    seen: dict[int, str] = {}
    for name, pin in _gpio_pins(gpio).items():
        if pin in hat:
            raise ConfigError(f"gpio.{name}", f"GPIO {pin} is used by {hat[pin]}", source)
        if pin in seen:
            raise ConfigError(f"gpio.{name}", f"GPIO {pin} is also gpio.{seen[pin]}", source)
        seen[pin] = name


def fault_led_gpio(path: str | Path) -> int:
    """The fault LED's pin from [gpio] if that much of the file is readable, else the default."""
    try:
        table = load_toml(path).get("gpio")
        fn = _validator("gpio")
        if table is not None and fn is not None:
            pins = _gpio_pins(fn(table, str(path)))
            for name, pin in pins.items():
                if "fault" in name:
                    return pin
    except ConfigError:
        pass
    return DEFAULT_FAULT_LED_GPIO


def signal_fault(path: str | Path, message: str, *, repeat_s: float = 60.0,
                 duration_s: float | None = None) -> None:
    """Blink the fault LED (fast, 5 Hz: "config fault, will not move") and repeat the reason
    in the journal, until stopped. Without GPIO (not a Pi) it still logs."""
    pin = fault_led_gpio(path)
    led: Any = None
    try:
        from gpiozero import LED

        led = LED(pin)
        led.blink(on_time=0.1, off_time=0.1)
    except Exception as exc:  # no pin factory, pin busy: the journal still says why
        log.error("cannot drive the fault LED on GPIO %d: %s", pin, exc)
    start = time.monotonic()
    try:
        while duration_s is None or time.monotonic() - start < duration_s:
            log.error("config refused, appliance will not move until it is fixed: %s", message)
            time.sleep(repeat_s if duration_s is None else min(repeat_s, duration_s))
    finally:
        if led is not None:
            led.off()
            led.close()


def cmd_check_config(args: argparse.Namespace) -> int:
    result = check_config(args.file)
    if result.ok:
        print(result.message)
        return 0
    print(f"exovoice check-config: error: {result.message}", flush=True)
    if args.signal_fault:
        signal_fault(args.file, result.message)
    return 1


def register(sub: Any) -> None:
    p = sub.add_parser("check-config", help="validate an appliance config file (boot check)",
                       description="Validate every table of an exovoice config file. Exit 0 "
                                   "if valid, 1 with the first error otherwise.")
    p.add_argument("file", metavar="FILE", help="config file, e.g. /boot/firmware/exovoice.toml")
    p.add_argument("--signal-fault", action="store_true",
                   help="if invalid, blink the fault LED and log the error until stopped")
    p.set_defaults(func=cmd_check_config)


__all__ = ["DEFAULT_FAULT_LED_GPIO", "VALIDATORS", "CheckResult", "TableValidator",
           "check_config", "fault_led_gpio", "register", "signal_fault"]
