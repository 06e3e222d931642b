"""``exovoice check-config``: the boot-time gate in front of the motion and voice processes."""

from __future__ import annotations

import itertools
import logging
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from appliance.config_check import DEFAULT_FAULT_LED_GPIO, check_config, signal_fault

from .conftest import REPO

SHIPPED = REPO / "config/exovoice.toml"


@pytest.fixture()
def boot_partition(tmp_path: Path) -> Path:
    """A copy of the shipped config and profiles laid out as on /boot/firmware."""
    shutil.copy(SHIPPED, tmp_path / "exovoice.toml")
    shutil.copytree(REPO / "config/profiles", tmp_path / "profiles")
    return tmp_path / "exovoice.toml"


def test_shipped_config_is_valid_on_the_boot_partition_layout(boot_partition: Path) -> None:
    result = check_config(boot_partition)
    assert result.ok, result.message
    assert {"motion", "can", "image"} <= set(result.parsed)


@pytest.mark.parametrize("edit,key", [
    (("[motion]", "[motoin]"), "motoin"),
    (("oscillator_hz = 12000000", "oscillator_hz = 11000000"), "image.can_hat.oscillator_hz"),
    (("interrupt_gpio = 25", "interrupt_gpio = 10"), "image.can_hat.interrupt_gpio"),
    (('channel = "can0"', "channel = 0"), "can.channel"),
    (("max_step_deg = 2.0", "max_step_deg = -2.0"), "motion.limits.max_step_deg"),
    (("[image.can_hat]", "[image.can_hat]\ncrystal_hz = 8000000"), "image.can_hat.crystal_hz"),
    (("[image]", "[image\n"), "(syntax)"),
])
def test_a_bad_edit_is_refused_naming_the_key(boot_partition: Path, edit: tuple[str, str],
                                              key: str) -> None:
    text = boot_partition.read_text()
    assert edit[0] in text
    boot_partition.write_text(text.replace(edit[0], edit[1], 1))
    result = check_config(boot_partition)
    assert not result.ok
    assert key in result.message
    assert result.parsed == {}


def test_missing_profile_is_refused_saying_where_it_looked(boot_partition: Path) -> None:
    text = boot_partition.read_text()
    boot_partition.write_text(text.replace('profile = "h3_default"', 'profile = "h3_mine"', 1))
    result = check_config(boot_partition)
    assert not result.ok and "motion.profile" in result.message
    assert "no profile named 'h3_mine'" in result.message
    assert str(boot_partition.parent / "profiles") in result.message
    assert "found: h3_default, paper_table2" in result.message


def test_a_copied_config_without_profiles_uses_the_shipped_ones(tmp_path: Path) -> None:
    copy = tmp_path / "elsewhere" / "exovoice.toml"
    copy.parent.mkdir()
    shutil.copy(SHIPPED, copy)
    result = check_config(copy)
    assert result.ok, result.message


def test_a_profile_beside_the_config_wins_over_the_shipped_one(boot_partition: Path) -> None:
    from appliance.motion.config import load_motion_config

    own = boot_partition.parent / "profiles" / "h3_default.toml"
    own.write_text(own.read_text().replace('name = "', 'name = "clinic copy of ', 1))
    assert load_motion_config(boot_partition).profile.name.startswith("clinic copy of ")


def test_missing_file_and_binary_garbage_are_refused(tmp_path: Path) -> None:
    assert not check_config(tmp_path / "absent.toml").ok
    junk = tmp_path / "junk.toml"
    junk.write_bytes(bytes(range(256)) * 4)
    assert not check_config(junk).ok


def test_command_exit_codes(boot_partition: Path) -> None:
    ok = subprocess.run([sys.executable, "-m", "appliance.cli", "check-config",
                         str(boot_partition)], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    boot_partition.write_text(boot_partition.read_text().replace("[can]", "[cna]"))
    bad = subprocess.run([sys.executable, "-m", "appliance.cli", "check-config",
                          str(boot_partition)], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1
    assert "cna: unknown table" in bad.stdout


def test_signal_fault_blinks_the_fault_led_and_logs(tmp_path: Path,
                                                    caplog: pytest.LogCaptureFixture) -> None:
    from gpiozero import Device
    from gpiozero.pins.mock import MockFactory

    bad = tmp_path / "exovoice.toml"
    bad.write_text("[motion\n")
    Device.pin_factory = MockFactory()
    try:
        with caplog.at_level(logging.ERROR, logger="exovoice.config"):
            signal_fault(bad, "bad file", repeat_s=0.1, duration_s=0.6)
        pin = Device.pin_factory.pin(DEFAULT_FAULT_LED_GPIO)
        states = [s.state for s in pin.states]
    finally:
        Device.pin_factory.close()
        Device.pin_factory = None
    # 5 Hz blinking for 0.6 s: several on/off transitions, and off once stopped.
    transitions = sum(1 for a, b in itertools.pairwise(states) if a != b)
    assert transitions >= 4, states
    assert states[-1] is False
    assert any("will not move" in r.getMessage() and "bad file" in r.getMessage()
               for r in caplog.records)


def test_led_on_a_moved_hat_interrupt_pin_is_refused(boot_partition: Path) -> None:
    """[gpio] and [image.can_hat] are each valid alone; together they would share a pin."""
    text = boot_partition.read_text()
    assert "led_ready_pin = 5" in text
    boot_partition.write_text(text.replace("interrupt_gpio = 25", "interrupt_gpio = 5"))
    result = check_config(boot_partition)
    assert not result.ok
    assert "gpio.led_ready_pin" in result.message and "interrupt" in result.message


def test_fault_led_pin_comes_from_the_gpio_table(boot_partition: Path) -> None:
    from appliance.config_check import fault_led_gpio

    text = boot_partition.read_text()
    assert "led_fault_pin = 26" in text
    boot_partition.write_text(text.replace("led_fault_pin = 26", "led_fault_pin = 21"))
    assert fault_led_gpio(boot_partition) == 21
    boot_partition.write_text("[gpio\n")  # unreadable: the documented default
    assert fault_led_gpio(boot_partition) == DEFAULT_FAULT_LED_GPIO
