"""The ``[image]`` table of ``config/exovoice.toml``: what ``make image`` bakes into the SD card.

These values describe the hardware around the Raspberry Pi (the CAN HAT's crystal and
interrupt line, extra USB headsets) and end up in ``config.txt`` and udev rules at build time.
They are parsed here, with the same validation as every other table, so that a typo is
refused by the build and by ``exovoice check-config`` rather than producing a HAT that never
receives a frame.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from appliance.settings import ConfigError, Section

#: BCM GPIO lines the MCP2515 HAT uses on SPI0 (MOSI 10, MISO 9, SCLK 11, CE0 8). The
#: interrupt line comes on top of these.
SPI0_GPIO: tuple[int, ...] = (8, 9, 10, 11)

_USB_ID = re.compile(r"^[0-9a-f]{4}$")
_MODEL = re.compile(r"^[A-Za-z0-9 ._()+-]{1,64}$")


@dataclass(frozen=True)
class CanHat:
    """MCP2515 on SPI0 CE0. The crystal must match the board (Waveshare RS485 CAN HAT:
    12 MHz; many others 8 or 16 MHz): a wrong value gives a wrong bit rate and no frames."""

    oscillator_hz: int = 12_000_000
    interrupt_gpio: int = 25
    spi_max_frequency_hz: int = 10_000_000

    @property
    def gpio_used(self) -> tuple[int, ...]:
        return (*SPI0_GPIO, self.interrupt_gpio)


@dataclass(frozen=True)
class Headset:
    """A USB headset dongle to use as the microphone, by its USB ids (lowercase hex)."""

    vendor_id: str
    product_id: str
    model: str


@dataclass(frozen=True)
class ImageConfig:
    hostname: str = "exovoice"
    can_hat: CanHat = CanHat()
    #: Headsets in addition to the ones udev/70-exovoice-headset-ids.rules already knows.
    headsets: tuple[Headset, ...] = ()


def parse_image_config(table: Any, source: str | None = None) -> ImageConfig:
    """Validate an ``[image]`` table (None gives the defaults)."""
    s = Section(table, "image", source)
    d = ImageConfig()
    hostname = s.string("hostname", d.hostname)
    if not re.fullmatch(r"[a-z0-9]([a-z0-9-]{0,30}[a-z0-9])?", hostname):
        raise s.error("hostname", "must be 1-32 lowercase letters, digits or '-'")
    h = s.section("can_hat")
    hat = CanHat(
        oscillator_hz=int(h.number("oscillator_hz", d.can_hat.oscillator_hz,
                                   min_value=4_000_000, max_value=25_000_000)),
        interrupt_gpio=h.integer("interrupt_gpio", d.can_hat.interrupt_gpio, min_value=2,
                                 max_value=27),
        spi_max_frequency_hz=h.integer("spi_max_frequency_hz", d.can_hat.spi_max_frequency_hz,
                                       min_value=100_000, max_value=10_000_000),
    )
    if hat.oscillator_hz not in (8_000_000, 10_000_000, 12_000_000, 16_000_000, 20_000_000):
        raise h.error("oscillator_hz", "must be the HAT's crystal: 8, 10, 12, 16 or 20 MHz "
                                       "(printed on the crystal can)")
    if hat.interrupt_gpio in SPI0_GPIO:
        raise h.error("interrupt_gpio", "is one of the SPI0 pins (GPIO 8-11) the HAT uses")
    h.reject_unknown()
    raw = s.raw("headset", [])
    if not isinstance(raw, list):
        raise s.error("headset", "must be an array of tables ([[image.headset]])")
    headsets = []
    for i, item in enumerate(raw):
        hs = Section(item, f"image.headset[{i}]", source)
        vendor = hs.string("vendor_id").lower()
        product = hs.string("product_id").lower()
        model = hs.string("model")
        for key, value in (("vendor_id", vendor), ("product_id", product)):
            if not _USB_ID.match(value):
                raise hs.error(key, f"must be 4 hex digits as lsusb prints them, got {value!r}")
        if not _MODEL.match(model):
            raise hs.error("model", "1-64 letters, digits, spaces and ._()+- only")
        hs.reject_unknown()
        headsets.append(Headset(vendor, product, model))
    s.reject_unknown()
    return ImageConfig(hostname=hostname, can_hat=hat, headsets=tuple(headsets))


__all__ = ["SPI0_GPIO", "CanHat", "ConfigError", "Headset", "ImageConfig",
           "parse_image_config"]
