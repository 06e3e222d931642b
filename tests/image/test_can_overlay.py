"""The MCP2515 device-tree overlay: compiled by the real ``dtc`` and applied by the real
``fdtoverlay`` (libfdt, the same merge the Pi firmware does) to a base tree shaped like the
upstream Raspberry Pi trees Debian's kernel ships: no labels, SPI0 disabled, no __symbols__.

``make image`` repeats the apply step against the real bcm2837/bcm2711 trees of the kernel
it installs; this CI check needs no arm64 packages.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from appliance.image_config import CanHat

from .conftest import IMAGE_DIR, load_image_module, require_tool

OVERLAY_SRC = IMAGE_DIR / "overlay/exovoice-mcp2515.dts"

# The parts of bcm283x.dtsi / bcm2711.dtsi the overlay touches, as the upstream trees have them.
BASE_DTS = """/dts-v1/;
/ {
	compatible = "raspberrypi,4-model-b", "brcm,bcm2711";
	#address-cells = <2>;
	#size-cells = <1>;
	soc {
		compatible = "simple-bus";
		#address-cells = <1>;
		#size-cells = <1>;
		gpio: gpio@7e200000 {
			compatible = "brcm,bcm2711-gpio";
			reg = <0x7e200000 0xb4>;
			gpio-controller;
			#gpio-cells = <2>;
			interrupt-controller;
			#interrupt-cells = <2>;
			spi0_gpio7 {
				brcm,pins = <7 8 9 10 11>;
				brcm,function = <4>;
			};
		};
		spi@7e204000 {
			compatible = "brcm,bcm2835-spi";
			reg = <0x7e204000 0x200>;
			#address-cells = <1>;
			#size-cells = <0>;
			status = "disabled";
		};
	};
	leds { compatible = "gpio-leds"; led { gpios = <&gpio 42 0>; }; };
};
"""


def _run(*cmd: str | Path) -> str:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, f"{cmd[0]} failed: {proc.stderr}"
    return proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def overlay(tmp_path_factory: pytest.TempPathFactory) -> Path:
    require_tool("dtc", "apt package device-tree-compiler")
    out = tmp_path_factory.mktemp("dt") / "exovoice-mcp2515.dtbo"
    proc = subprocess.run(["dtc", "-@", "-I", "dts", "-O", "dtb", "-o", str(out),
                           str(OVERLAY_SRC)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip() == "", f"dtc warned:\n{proc.stderr}"
    return out


@pytest.fixture()
def merged(overlay: Path, tmp_path: Path) -> Path:
    require_tool("fdtoverlay", "apt package device-tree-compiler")
    base_src = tmp_path / "base.dts"
    base_src.write_text(BASE_DTS)
    base = tmp_path / "base.dtb"
    _run("dtc", "-I", "dts", "-O", "dtb", "-o", base, base_src)  # no -@: like Debian's
    merged = tmp_path / "merged.dtb"
    # Without the symbol the overlay's <&gpio> cannot be resolved: the firmware would drop it.
    failed = subprocess.run(["fdtoverlay", "-i", str(base), "-o", str(merged), str(overlay)],
                            capture_output=True, text=True)
    assert failed.returncode != 0
    _run(IMAGE_DIR / "dtb-add-symbols.sh", base)
    _run(IMAGE_DIR / "dtb-add-symbols.sh", base)  # idempotent: the kernel hook reruns it
    _run("fdtoverlay", "-i", base, "-o", merged, overlay)
    return merged


def _get(dtb: Path, node: str, prop: str, kind: str = "u") -> str:
    return _run("fdtget", "-t", kind, dtb, node, prop).strip()


def test_overlay_puts_an_mcp2515_on_spi0_ce0(merged: Path) -> None:
    spi = "/soc/spi@7e204000"
    can = f"{spi}/can@0"
    assert _get(merged, spi, "status", "s") == "okay"
    assert _get(merged, can, "compatible", "s") == "microchip,mcp2515"
    assert _get(merged, can, "reg") == "0"
    assert _get(merged, can, "interrupts") == "25 8"  # GPIO 25, active-low level
    gpio_phandle = _get(merged, "/soc/gpio@7e200000", "phandle")
    assert _get(merged, can, "interrupt-parent") == gpio_phandle
    osc_phandle = _get(merged, can, "clocks")
    osc = "/exovoice-can-osc"
    assert _get(merged, osc, "phandle") == osc_phandle
    assert _get(merged, osc, "clock-frequency") == "12000000"
    # SPI0 pins muxed to ALT0, the interrupt pin an input with pull-up.
    pins = _get(merged, spi, "pinctrl-0")
    spi_pins = "/soc/gpio@7e200000/exovoice_spi0_pins"
    assert _get(merged, spi_pins, "phandle") == pins
    assert _get(merged, spi_pins, "brcm,pins") == "8 9 10 11"
    assert _get(merged, spi_pins, "brcm,function") == "4"
    assert _get(merged, "/soc/gpio@7e200000/exovoice_can_int_pins", "brcm,pins") == "25"


def _overrides(dtbo: Path) -> dict[str, list[tuple[int, str]]]:
    """__overrides__ as name -> [(target phandle, "property:offset"), ...]."""
    names = _run("fdtget", "-p", dtbo, "/__overrides__").split()
    out = {}
    for name in names:
        raw = bytes(int(b, 16) for b in _run("fdtget", "-t", "bx", dtbo, "/__overrides__",
                                             name).split())
        items, i = [], 0
        while i < len(raw):
            phandle = int.from_bytes(raw[i:i + 4], "big")
            end = raw.index(b"\0", i + 4)
            items.append((phandle, raw[i + 4:end].decode()))
            i = end + 1
        out[name] = items
    return out


def _node_with_phandle(dtbo: Path, phandle: int) -> str:
    dts = _run("dtc", "-q", "-I", "dtb", "-O", "dts", dtbo)
    stack: list[str] = []
    for line in dts.splitlines():
        s = line.strip()
        m = re.match(r"^(?:[\w,]+:\s*)?([\w,@.-]+) \{$", s)
        if m:
            stack.append(m.group(1))
        elif s == "};":
            stack.pop()
        elif s == f"phandle = <{phandle:#04x}>;":
            return stack[-1]
    raise AssertionError(f"no node with phandle {phandle}")


def test_overrides_the_config_sets_point_at_the_right_cells(overlay: Path) -> None:
    """The firmware writes dtoverlay=...,interrupt=N into these (node, property, cell)."""
    ov = _overrides(overlay)
    assert set(ov) == {"oscillator", "interrupt", "spimaxfrequency"}
    where = {name: [(_node_with_phandle(overlay, ph), target) for ph, target in items]
             for name, items in ov.items()}
    assert where["oscillator"] == [("exovoice-can-osc", "clock-frequency:0")]
    assert where["spimaxfrequency"] == [("can@0", "spi-max-frequency:0")]
    assert where["interrupt"] == [("exovoice_can_int_pins", "brcm,pins:0"),
                                  ("can@0", "interrupts:0")]


def test_config_txt_line_uses_exactly_the_overlay_parameters(overlay: Path) -> None:
    render = load_image_module("render")
    text = render.render_config_txt(CanHat(oscillator_hz=16_000_000, interrupt_gpio=24,
                                           spi_max_frequency_hz=8_000_000))
    line = next(x for x in text.splitlines() if x.startswith("dtoverlay="))
    name, *params = line.removeprefix("dtoverlay=").split(",")
    assert name == OVERLAY_SRC.stem
    given = dict(p.split("=") for p in params)
    assert given == {"oscillator": "16000000", "interrupt": "24", "spimaxfrequency": "8000000"}
    assert set(given) <= set(_overrides(overlay))
