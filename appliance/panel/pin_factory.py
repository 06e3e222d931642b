"""Finding gpiozero's pin factory, with one line that says what to do when there is none.

Without a Pi's GPIO, gpiozero warns once per fallback it tries (four ``PinFactoryFallback``
warnings) and then raises "Unable to load any default pin factory!", which tells a bench user
neither why nor how to go on. The panel asks here first, with those warnings silenced.
"""

from __future__ import annotations

import warnings


class PanelUnavailable(RuntimeError):
    """No GPIO pin factory: the e-stop button and status LEDs cannot be driven."""


HINT = ("no GPIO pin factory: on a bench machine (not a Pi) run without the panel "
        "(exovoice motion --no-gpio; stop with `exovoice send stop`) or on gpiozero's mock "
        "pins (GPIOZERO_PIN_FACTORY=mock); on the appliance this is a fault of the GPIO "
        "driver (lgpio, /dev/gpiochip*)")


def ensure_pin_factory() -> None:
    """Load gpiozero's default pin factory (honours GPIOZERO_PIN_FACTORY) or raise
    PanelUnavailable: HINT plus why each factory failed (gpiozero's fallback warnings,
    collected instead of printed, or the named factory's own error)."""
    from gpiozero import Device
    from gpiozero.exc import PinFactoryFallback

    if Device.pin_factory is not None:
        return
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PinFactoryFallback)
        try:
            Device.ensure_pin_factory()
        except Exception as exc:  # BadPinFactory, or a named factory's own error (lgpio)
            causes = [str(w.message) for w in caught
                      if issubclass(w.category, PinFactoryFallback)]
            detail = "; ".join([*causes, f"{type(exc).__name__}: {exc}"])
            raise PanelUnavailable(f"{HINT} [{detail}]") from None
