"""The udev rules, run by the real ``udevadm test`` against synthetic devices.

udevadm reads a device's attributes, parents and drivers from sysfs, so each test builds the
sysfs tree a Raspberry Pi shows for the device (USB headset sound card, MCP2515 network
interface, GPIO chip) in a temporary directory and bind-mounts it over /sys inside a private
mount and network namespace (with its own /dev and /run): the host's devices, interfaces and
udev database are never touched. Any parser warning about the rules fails the test.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

from appliance.image_config import Headset

from .conftest import UDEV_DIR, load_image_module, require_root, require_tool

GPIO_GID = 990


def _dev(sysfs: Path, devpath: str, subsystem: str, uevent: dict[str, str],
         attrs: dict[str, str] | None = None, driver: str | None = None) -> Path:
    """One device directory in the fake sysfs, with subsystem (and driver) links."""
    d = sysfs / devpath.lstrip("/")
    d.mkdir(parents=True)
    (d / "uevent").write_text("".join(f"{k}={v}\n" for k, v in uevent.items()))
    for name, value in (attrs or {}).items():
        (d / name).write_text(value + "\n")
    kind = "class" if subsystem in ("sound", "net") else "bus"
    target = sysfs / kind / subsystem
    target.mkdir(parents=True, exist_ok=True)
    (d / "subsystem").symlink_to(os.path.relpath(target, d))
    if driver:
        drv = sysfs / "bus" / subsystem / "drivers" / driver
        drv.mkdir(parents=True, exist_ok=True)
        (d / "driver").symlink_to(os.path.relpath(drv, d))
    return d


def _udevadm_test(tmp_path: Path, devpath: str, rules: list[Path]) -> tuple[str, str]:
    """Run ``udevadm test --action=add`` on one fake device with only the given rules."""
    require_root("private mount namespace for the fake sysfs")
    require_tool("unshare", "util-linux")
    udevadm = require_tool("udevadm", "udev package")
    rules_dir = tmp_path / "rules.d"
    rules_dir.mkdir()
    for rule in rules:
        (rules_dir / rule.name).write_text(rule.read_text())
    group = tmp_path / "group"
    group.write_text(Path("/etc/group").read_text() + f"gpio:x:{GPIO_GID}:\n")
    empty = tmp_path / "empty"
    empty.mkdir()
    (tmp_path / "dev").mkdir()
    script = f"""
set -e
mount --bind {tmp_path}/sys /sys
mount -t tmpfs none /run
mkdir -p /run/udev/rules.d
mount --bind {tmp_path}/dev /dev
mknod -m 666 /dev/null c 1 3
mount --bind {group} /etc/group
for d in /etc/udev/rules.d /run/udev/rules.d /usr/lib/udev/rules.d /lib/udev/rules.d \
         /usr/local/lib/udev/rules.d; do
    [ -d "$d" ] && mount --bind {empty} "$d"
done
mount --bind {rules_dir} /etc/udev/rules.d
SYSTEMD_DEVICE_VERIFY_SYSFS=0 SYSTEMD_LOG_LEVEL=debug exec {udevadm} test --action=add /sys{devpath}
"""
    proc = subprocess.run(["unshare", "--mount", "--net", "--propagation", "private",
                           "sh", "-c", script], capture_output=True, text=True, timeout=60)
    log = proc.stderr
    for line in log.splitlines():
        if "rules.d/" in line and ("ignoring" in line or "Invalid" in line):
            pytest.fail(f"udev rules parser warning: {line}")
    assert proc.returncode == 0, log[-3000:]
    return proc.stdout, log


def _props(stdout: str) -> dict[str, str]:
    return dict(line.split("=", 1) for line in stdout.splitlines() if "=" in line)


USB = "/devices/platform/soc/3f980000.usb/usb1/1-1/1-1.3"
CARD = f"{USB}/1-1.3:1.0/sound/card1"
HEADSET_RULES = [UDEV_DIR / "70-exovoice-headset-ids.rules", UDEV_DIR / "71-exovoice-headset.rules"]


def _usb_sound_card(sysfs: Path, vendor: str, product: str) -> Path:
    _dev(sysfs, USB, "usb", {"DEVTYPE": "usb_device", "PRODUCT": f"{vendor}/{product}/1"},
         {"idVendor": vendor, "idProduct": product})
    _dev(sysfs, f"{USB}/1-1.3:1.0", "usb", {"DEVTYPE": "usb_interface"}, driver="snd-usb-audio")
    return _dev(sysfs, CARD, "sound", {}, {"id": "H600", "number": "1"})


def test_h600_headset_gets_stable_alsa_name_and_restarts_voice(tmp_path: Path) -> None:
    card = _usb_sound_card(tmp_path / "sys", "046d", "0a29")
    out, log = _udevadm_test(tmp_path, CARD, HEADSET_RULES)
    props = _props(out)
    assert props.get("EXOVOICE_HEADSET") == "1"
    assert props.get("EXOVOICE_HEADSET_MODEL") == "Logitech H600"
    assert "exovoice-headset-added.service" in props.get("SYSTEMD_WANTS", "").split()
    assert ":systemd:" in props.get("TAGS", "")
    # The card id is written through sysfs (into the fake tree here): ALSA calls it exoheadset.
    assert "writing 'exoheadset'" in log
    assert (card / "id").read_text().strip() == "exoheadset"


def test_other_usb_sound_card_is_left_alone(tmp_path: Path) -> None:
    card = _usb_sound_card(tmp_path / "sys", "0d8c", "0014")  # a generic USB sound card
    out, _ = _udevadm_test(tmp_path, CARD, HEADSET_RULES)
    props = _props(out)
    assert "EXOVOICE_HEADSET" not in props
    assert "SYSTEMD_WANTS" not in props
    assert (card / "id").read_text().strip() == "H600"


def test_configured_extra_headset_is_recognised(tmp_path: Path) -> None:
    """Headsets listed in [image.headset] become a local rules file at build time."""
    render = load_image_module("render")
    local = tmp_path / "70-exovoice-headset-local.rules"
    local.write_text(render.render_local_rules([Headset("1395", "0025", "EPOS PC 8 USB")]))
    _usb_sound_card(tmp_path / "sys", "1395", "0025")
    out, log = _udevadm_test(tmp_path, CARD, [local, *HEADSET_RULES])
    props = _props(out)
    assert props.get("EXOVOICE_HEADSET_MODEL") == "EPOS PC 8 USB"
    assert "exovoice-headset-added.service" in props.get("SYSTEMD_WANTS", "")
    assert "writing 'exoheadset'" in log


def _can_netdev(sysfs: Path, parent: str, subsystem: str, driver: str, kernel_name: str,
                ifindex: int) -> str:
    _dev(sysfs, parent, subsystem, {"DRIVER": driver}, driver=driver)
    net = f"{parent}/net/{kernel_name}"
    _dev(sysfs, net, "net", {"INTERFACE": kernel_name, "IFINDEX": str(ifindex)},
         {"ifindex": str(ifindex), "type": "280"})  # ARPHRD_CAN
    return net


def test_mcp2515_is_can0_even_when_probed_second(tmp_path: Path) -> None:
    spi = "/devices/platform/soc/3f204000.spi/spi_master/spi0/spi0.0"
    net = _can_netdev(tmp_path / "sys", spi, "spi", "mcp251x", "can1", 4242)
    out, log = _udevadm_test(tmp_path, net, [UDEV_DIR / "72-exovoice-can.rules"])
    assert _props(out).get("EXOVOICE_CAN_HAT") == "1"
    assert re.search(r"72-exovoice-can.rules:\d+ NAME 'can0'", log), log[-2000:]


def test_usb_can_adapter_cannot_take_can0(tmp_path: Path) -> None:
    usb = "/devices/platform/soc/3f980000.usb/usb1/1-1/1-1.4/1-1.4:1.0"
    net = _can_netdev(tmp_path / "sys", usb, "usb", "gs_usb", "can0", 4243)
    out, log = _udevadm_test(tmp_path, net, [UDEV_DIR / "72-exovoice-can.rules"])
    assert "EXOVOICE_CAN_HAT" not in _props(out)
    assert re.search(r"72-exovoice-can.rules:\d+ NAME 'usbcan0'", log), log[-2000:]


def test_gpio_chip_is_group_gpio_0660(tmp_path: Path) -> None:
    chip = "/devices/platform/soc/3f200000.gpio/gpiochip0"
    _dev(tmp_path / "sys", chip, "gpio", {"MAJOR": "254", "MINOR": "0", "DEVNAME": "gpiochip0"})
    _, log = _udevadm_test(tmp_path, chip, [UDEV_DIR / "60-exovoice-gpio.rules"])
    assert f"GROUP {GPIO_GID}" in log
    assert "MODE 0660" in log


@pytest.mark.parametrize("rules", sorted(UDEV_DIR.glob("*.rules")), ids=lambda p: p.name)
def test_every_rules_file_parses_cleanly(tmp_path: Path, rules: Path) -> None:
    chip = "/devices/platform/soc/3f200000.gpio/gpiochip0"
    _dev(tmp_path / "sys", chip, "gpio", {"MAJOR": "254", "MINOR": "0", "DEVNAME": "gpiochip0"})
    _, log = _udevadm_test(tmp_path, chip, [rules])
    assert f"Reading rules file: /etc/udev/rules.d/{rules.name}" in log
