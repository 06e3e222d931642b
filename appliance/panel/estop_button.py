"""The e-stop button: a press stops at once (from gpiozero's callback thread, without waiting
for the next control tick); a long press, released, is the reset action.

This is a protective stop (the H3 holds its joints). The H3's own power switch remains the
real emergency stop.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from appliance.panel.config import GpioConfig

log = logging.getLogger(__name__)


class EStopButton:
    """Wraps a gpiozero ``Button`` with pull-up and a leading-edge debounce of our own.

    gpiozero's ``bounce_time`` on the Pi's lgpio factory reports a change only after the
    level has been stable for the bounce time, which would delay every stop by that much
    (20 ms would already miss the 10 ms budget). Here the first edge acts at once and edges
    within ``debounce_s`` after an accepted edge are ignored; a noise spike can then cause a
    spurious stop, which is the safe side.

    ``on_press`` runs in gpiozero's event thread the moment the contact changes; it must be
    quick and thread-safe (the motion process sends the hold frame from it).
    ``on_long_press`` runs when the button is *released* after being held for at least
    ``reset_hold_s``: the reset happens with the button back at rest, so a button that stays
    actuated (or, with normally-closed wiring, a cut wire) can never reset anything.
    """

    def __init__(self, config: GpioConfig, on_press: Callable[[], None],
                 on_long_press: Callable[[], None]) -> None:
        from gpiozero import Button

        self.config = config
        self._on_press = on_press
        self._on_long_press = on_long_press
        self.press_count = 0
        self.last_press_s: float | None = None
        self.ignored_edges = 0
        self._last_edge_s = -1e9
        self._button = Button(config.estop_pin, pull_up=True, bounce_time=None)
        self._normally_closed = config.estop_contact == "normally_closed"
        # gpiozero's "pressed" = pin pulled low = contact closed.
        if self._normally_closed:
            self._button.when_released = self._pressed
            self._button.when_pressed = self._released
        else:
            self._button.when_pressed = self._pressed
            self._button.when_released = self._released

    @property
    def is_pressed(self) -> bool:
        """True while the stop is actuated (normally-closed wiring: or the wire is cut)."""
        closed = bool(self._button.is_pressed)
        return not closed if self._normally_closed else closed

    def _debounced(self, now_s: float) -> bool:
        """True if this edge is contact bounce of the previous accepted edge."""
        if now_s - self._last_edge_s < self.config.debounce_s:
            self.ignored_edges += 1
            return True
        self._last_edge_s = now_s
        return False

    def _pressed(self) -> None:
        now = time.monotonic()
        if self._debounced(now):
            return
        self.press_count += 1
        self.last_press_s = now
        try:
            self._on_press()
        except Exception:  # a failing callback must not kill gpiozero's event thread
            log.exception("e-stop press handler failed")

    def _released(self) -> None:
        now = time.monotonic()
        if self._debounced(now):
            return
        pressed_at = self.last_press_s
        if pressed_at is None:
            return
        held_s = now - pressed_at
        if held_s >= self.config.reset_hold_s:
            log.info("e-stop: long press (%.1f s) released: reset requested", held_s)
            try:
                self._on_long_press()
            except Exception:
                log.exception("e-stop long-press handler failed")

    def close(self) -> None:
        self._button.close()
