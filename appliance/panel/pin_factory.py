"""Finding gpiozero's pin factory, with one line that says what to do when there is none.

Without a Pi's GPIO, gpiozero warns once per fallback it tries (four ``PinFactoryFallback``
warnings) and then raises "Unable to load any default pin factory!", which tells a bench user
neither why nor how to go on. The panel asks here first, with those warnings silenced.
"""

from __future__ import annotations

import warnings


class PanelUnavailable(RuntimeError):
    """No GPIO pin factory: the e-stop button and status LEDs cannot be driven."""


HINT = ("no GPIO pin factory (not a Raspberry Pi, or lgpio missing): for bench work run "
        "without the panel (exovoice motion --no-gpio, or [gpio] enabled = false; then "
        "stop with `exovoice send stop`), or try it on gpiozero's mock pins with "
        "GPIOZERO_PIN_FACTORY=mock")


def ensure_pin_factory() -> None:
    """Load gpiozero's default pin factory (honours GPIOZERO_PIN_FACTORY) or raise
    PanelUnavailable with HINT."""
    from gpiozero import Device
    from gpiozero.exc import BadPinFactory, PinFactoryFallback

    if Device.pin_factory is not None:
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PinFactoryFallback)
        try:
            Device.ensure_pin_factory()
        except BadPinFactory as exc:
            raise PanelUnavailable(f"{HINT} [{exc}]") from None
