"""The GPIO panel: the e-stop button (a protective stop: hold, latched) and the status LEDs.

Built on gpiozero so the same code runs on the Pi (lgpio) and in tests (gpiozero's own
MockFactory). The H3's own power switch remains the real emergency stop.
"""
