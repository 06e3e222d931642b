"""Six status LEDs, each with its own pattern so they can be told apart even at a glance
or by someone who cannot see the colours:

=========  ==========================================  ===================================
LED        pattern                                     meaning
=========  ==========================================  ===================================
ready      steady on                                   loop running, no fault, no e-stop
command    one 0.3 s flash                             a command was heard and accepted
refused    three quick flashes (0.1 s on / 0.1 s off)  a command was heard and refused
walking    slow blink (0.5 s on / 0.5 s off)           initiation, walk or completion
fault      fast blink (0.1 s on / 0.1 s off)           latched fault or voice lost; reset
estop      double flash every second                   e-stop latched; long press to reset
=========  ==========================================  ===================================

The methods only touch a LED when its state changes (gpiozero starts a thread per blink),
so the motion loop can call ``show`` every tick at almost no cost. A lock makes calls from
the e-stop callback thread and the loop thread safe.
"""

from __future__ import annotations

import itertools
import threading
from dataclasses import dataclass

from appliance.panel.config import GpioConfig

FLASH_ON_S = 0.3
REFUSED_ON_S = 0.1
REFUSED_FLASHES = 3
WALK_BLINK_S = 0.5
FAULT_BLINK_S = 0.1
#: One second of the e-stop pattern in 0.1 s steps: on, off, on, then off.
ESTOP_PATTERN = (1, 0, 1, 0, 0, 0, 0, 0, 0, 0)
ESTOP_STEP_S = 0.1


@dataclass(frozen=True)
class PanelStatus:
    """The steady LEDs' wanted state; flashes are events (``command_accepted`` ...)."""

    ready: bool = False
    walking: bool = False
    fault: bool = False
    estop: bool = False


class StatusLeds:
    def __init__(self, config: GpioConfig) -> None:
        from gpiozero import LED

        pins = config.led_pins()
        self.leds = {name: LED(pin) for name, pin in pins.items()}
        self._status = PanelStatus()
        self._lock = threading.Lock()

    @property
    def status(self) -> PanelStatus:
        return self._status

    def show(self, status: PanelStatus) -> None:
        with self._lock:
            old, self._status = self._status, status
            if status.ready != old.ready:
                self.leds["ready"].value = status.ready
            if status.walking != old.walking:
                led = self.leds["walking"]
                if status.walking:
                    led.blink(on_time=WALK_BLINK_S, off_time=WALK_BLINK_S)
                else:
                    led.off()
            if status.fault != old.fault:
                led = self.leds["fault"]
                if status.fault:
                    led.blink(on_time=FAULT_BLINK_S, off_time=FAULT_BLINK_S)
                else:
                    led.off()
            if status.estop != old.estop:
                led = self.leds["estop"]
                if status.estop:
                    led.source_delay = ESTOP_STEP_S
                    led.source = itertools.cycle(ESTOP_PATTERN)
                else:
                    led.source = None
                    led.off()

    def set_estop(self, latched: bool) -> None:
        """From the button thread: show the e-stop at once (and drop ready)."""
        s = self._status
        self.show(PanelStatus(ready=s.ready and not latched, walking=s.walking, fault=s.fault,
                              estop=latched))

    def command_accepted(self) -> None:
        with self._lock:
            self.leds["command"].blink(on_time=FLASH_ON_S, off_time=0.0, n=1)

    def command_refused(self) -> None:
        with self._lock:
            self.leds["refused"].blink(on_time=REFUSED_ON_S, off_time=REFUSED_ON_S,
                                       n=REFUSED_FLASHES)

    def close(self) -> None:
        with self._lock:
            for led in self.leds.values():
                led.source = None
                led.close()
