"""The image test's static checks of the boot partition (cmdline.txt, config.txt), which the
QEMU boot never exercises: they must pass the shipped layout and catch the mistakes."""

from __future__ import annotations

import pytest

from .conftest import REPO, load_image_module

boot_test = load_image_module("boot_test")

GOOD = ("console=tty0 console=ttyS1,115200 root=LABEL=EXOROOT fsck.repair=yes net.ifnames=0 "
        "cma=64M rootwait ro isolcpus=3 systemd.show_status=auto\n")


def _results(text: str) -> tuple[list[str], list[str]]:
    r = boot_test.Results()
    boot_test.check_cmdline(text, r)
    return r.passed, r.failed


def test_the_cmdline_the_image_writes_passes() -> None:
    passed, failed = _results(GOOD)
    assert not failed and len(passed) == 4


@pytest.mark.parametrize(("text", "what"), [
    (GOOD.replace(" ro ", " rw ro "), "mounts the root ro"),
    (GOOD.replace(" ro ", " rw "), "mounts the root ro"),
    (GOOD.replace("isolcpus", "isolcpu"), "only options"),
    (GOOD.replace("LABEL=EXOROOT", "/dev/mmcblk0p2"), "by its label"),
    (GOOD + "quiet\n", "one line"),
])
def test_cmdline_mistakes_fail(text: str, what: str) -> None:
    _, failed = _results(text)
    assert any(what in line for line in failed), failed


def test_config_txt_files_are_the_ones_the_firmware_loads() -> None:
    text = ("# raspi-firmware\n[pi4]\nmax_framebuffers=2\n[all]\nkernel=vmlinuz-6.1.0-arm64\n"
            "initramfs initrd.img-6.1.0-arm64 followkernel\narm_64bit=1\n"
            "dtoverlay=exovoice-mcp2515,oscillator=12000000,interrupt=25\ndtoverlay=\n"
            "dtparam=spi=on  # comment\ndevice_tree=bcm2711-rpi-4-b.dtb\n")
    assert boot_test.config_txt_files(text) == [
        "vmlinuz-6.1.0-arm64", "initrd.img-6.1.0-arm64", "overlays/exovoice-mcp2515.dtbo",
        "bcm2711-rpi-4-b.dtb"]


def test_the_cmdline_options_of_the_build_are_all_known() -> None:
    """What image/rootfs adds to cmdline.txt must pass the same allowlist."""
    extra = (REPO / "image/rootfs/etc/default/raspi-extra-cmdline").read_text().split()
    assert all(t.split("=", 1)[0] in boot_test.KNOWN_CMDLINE for t in extra), extra
