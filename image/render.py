"""Render the build-time files that depend on the ``[image]`` table of the config.

Run by image/build.sh with the checkout's own venv (``python image/render.py CONFIG OUTDIR``);
writes ``config-txt.extra`` (the lines raspi-firmware appends to the boot partition's
config.txt: the MCP2515 overlay with this HAT's crystal and interrupt pin) and
``70-exovoice-headset-local.rules`` (extra headsets). Kept apart from the shell
build so both can be tested on a machine that cannot build an image.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from pathlib import Path

from appliance.image_config import CanHat, Headset, ImageConfig, parse_image_config
from appliance.settings import load_toml

OVERLAY_NAME = "exovoice-mcp2515"


def render_config_txt(hat: CanHat) -> str:
    """Lines for config.txt (Debian's raspi-firmware appends /etc/default/raspi-firmware-custom,
    where the build puts them)."""
    return (
        "# exovoice: MCP2515 CAN HAT on SPI0 CE0 (overlay source: image/overlay/"
        f"{OVERLAY_NAME}.dts)\n"
        "# The overlay enables SPI0 itself: dtparam=spi=on has no effect on Debian's upstream\n"
        "# device trees. (The serial console on pins 8/10 is raspi-firmware's enable_uart=1.)\n"
        f"dtoverlay={OVERLAY_NAME},oscillator={hat.oscillator_hz},"
        f"interrupt={hat.interrupt_gpio},spimaxfrequency={hat.spi_max_frequency_hz}\n"
    )


def render_local_rules(headsets: Iterable[Headset]) -> str:
    """udev lines marking extra headset dongles, read before 71-exovoice-headset.rules."""
    lines = [
        "# exovoice: headsets from [image.headset] in the config this image was built with.",
        'SUBSYSTEM!="sound", GOTO="exovoice_headset_local_end"',
        'KERNEL!="card[0-9]*", GOTO="exovoice_headset_local_end"',
    ]
    for h in headsets:
        lines.append(
            f'ATTRS{{idVendor}}=="{h.vendor_id}", ATTRS{{idProduct}}=="{h.product_id}", '
            f'ENV{{EXOVOICE_HEADSET}}="1", ENV{{EXOVOICE_HEADSET_MODEL}}="{h.model}"'
        )
    lines.append('LABEL="exovoice_headset_local_end"')
    return "\n".join(lines) + "\n"


def load_image_config(config_path: Path) -> ImageConfig:
    data = load_toml(config_path)
    return parse_image_config(data.get("image"), str(config_path))


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: render.py CONFIG.toml OUTDIR", file=sys.stderr)
        return 2
    cfg = load_image_config(Path(argv[0]))
    out = Path(argv[1])
    out.mkdir(parents=True, exist_ok=True)
    (out / "config-txt.extra").write_text(render_config_txt(cfg.can_hat))
    (out / "70-exovoice-headset-local.rules").write_text(render_local_rules(cfg.headsets))
    (out / "hostname").write_text(cfg.hostname + "\n")
    print(f"image config: hostname {cfg.hostname}, MCP2515 {cfg.can_hat.oscillator_hz} Hz "
          f"crystal, interrupt GPIO {cfg.can_hat.interrupt_gpio}, "
          f"{len(cfg.headsets)} extra headset(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
