"""The appliance's systemd units, checked by the real ``systemd-analyze`` and against the
properties the motion process's safety depends on (real-time scheduling, watchdog, restart,
unprivileged user, socket directory permissions).

``systemd-analyze verify --root`` loads the units the way PID 1 would on the image: the units
go into a scratch root next to this machine's own systemd units, with an executable standing
in for /opt/exovoice/venv/bin/exovoice (verify only checks that the command exists). verify
reports unknown keys and unparsable values as warnings with exit code 0, so any line it
prints fails the test.
"""

from __future__ import annotations

import configparser
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

from .conftest import IMAGE_DIR, REPO, UDEV_DIR, require_tool

UNITS = sorted((IMAGE_DIR / "systemd").glob("*.service"))
UNIT_NAMES = [u.name for u in UNITS]


def _parse_unit(path: Path) -> dict[str, dict[str, list[str]]]:
    """Unit file as section -> key -> every value (units may repeat a key)."""
    out: dict[str, dict[str, list[str]]] = {}
    section = ""
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            section = line[1:-1]
            out.setdefault(section, {})
            continue
        key, _, value = line.partition("=")
        out[section].setdefault(key.strip(), []).append(value.strip())
    return out


def _one(unit: dict[str, dict[str, list[str]]], section: str, key: str) -> str:
    values = unit.get(section, {}).get(key)
    assert values, f"[{section}] {key}= missing"
    return values[-1]


@pytest.fixture(scope="module")
def scratch_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    require_tool("systemd-analyze", "apt package systemd")
    host_units = next((p for p in (Path("/usr/lib/systemd/system"), Path("/lib/systemd/system"))
                       if (p / "sysinit.target").exists()), None)
    if host_units is None:
        pytest.fail("systemd-analyze present but no systemd units (sysinit.target) found")
    root = tmp_path_factory.mktemp("root")
    (root / "usr/lib/systemd").mkdir(parents=True)
    shutil.copytree(host_units, root / "usr/lib/systemd/system", symlinks=True)
    (root / "usr/bin").mkdir(parents=True)
    (root / "bin").symlink_to("usr/bin")
    systemctl = shutil.which("systemctl")
    assert systemctl, "systemctl missing although systemd-analyze exists"
    shutil.copy2(systemctl, root / "usr/bin/systemctl")
    exe = root / "opt/exovoice/venv/bin/exovoice"
    exe.parent.mkdir(parents=True)
    exe.write_text("#!/bin/sh\nexit 0\n")
    exe.chmod(0o755)
    etc = root / "etc/systemd/system"
    etc.mkdir(parents=True)
    for unit in UNITS:
        shutil.copy2(unit, etc / unit.name)
    return root


def test_units_exist() -> None:
    for name in ("exovoice-motion.service", "exovoice-voice.service",
                 "exovoice-config.service", "exovoice-config-fault.service",
                 "exovoice-headset-added.service"):
        assert name in UNIT_NAMES


def test_systemd_analyze_verify_is_silent(scratch_root: Path) -> None:
    proc = subprocess.run(
        ["systemd-analyze", "verify", "--man=no", f"--root={scratch_root}", *UNIT_NAMES],
        capture_output=True, text=True, timeout=120)
    output = (proc.stdout + proc.stderr).strip()
    assert proc.returncode == 0, output
    assert output == "", f"systemd-analyze verify warned:\n{output}"


@pytest.mark.parametrize("name,max_exposure", [("exovoice-motion.service", 2.5),
                                               ("exovoice-voice.service", 1.5)])
def test_security_exposure_stays_low(scratch_root: Path, name: str, max_exposure: float
                                     ) -> None:
    """systemd's own exposure score (0 = locked down, 10 = root with everything)."""
    proc = subprocess.run(
        ["systemd-analyze", "security", "--offline=yes", f"--root={scratch_root}",
         f"--threshold={int(max_exposure * 10)}", "--no-pager", name],
        capture_output=True, text=True, timeout=120)
    last = [line for line in proc.stdout.splitlines() if "Overall exposure" in line]
    assert proc.returncode == 0, "\n".join(last) or proc.stderr
    print(last[0] if last else proc.stdout[-200:])


def test_motion_unit_is_realtime_watchdogged_and_unprivileged() -> None:
    u = _parse_unit(IMAGE_DIR / "systemd/exovoice-motion.service")
    assert _one(u, "Service", "Type") == "notify"
    assert _one(u, "Service", "Restart") == "always"
    assert _one(u, "Service", "CPUSchedulingPolicy") == "fifo"
    prio = int(_one(u, "Service", "CPUSchedulingPriority"))
    assert 1 <= prio <= int(_one(u, "Service", "LimitRTPRIO")) <= 99
    assert _one(u, "Service", "LimitMEMLOCK") == "infinity"
    watchdog = _one(u, "Service", "WatchdogSec")
    assert watchdog.endswith("s") and 0 < float(watchdog[:-1]) <= 5
    # Its own core: a single CPU, and the voice process kept off it.
    motion_cpus = _one(u, "Service", "CPUAffinity")
    assert motion_cpus.isdigit()
    voice = _parse_unit(IMAGE_DIR / "systemd/exovoice-voice.service")
    lo, _, hi = _one(voice, "Service", "CPUAffinity").partition("-")
    assert not int(lo) <= int(motion_cpus) <= int(hi or lo)
    assert _one(u, "Service", "User") == "exovoice"
    assert set(_one(u, "Service", "AmbientCapabilities").split()) == {"CAP_SYS_NICE",
                                                                      "CAP_IPC_LOCK"}
    assert set(_one(u, "Service", "CapabilityBoundingSet").split()) == {"CAP_SYS_NICE",
                                                                        "CAP_IPC_LOCK"}
    assert _one(u, "Service", "NoNewPrivileges") == "yes"
    assert _one(u, "Service", "ProtectSystem") == "strict"
    # No IP: the intent socket is the only way in.
    assert _one(u, "Service", "IPAddressDeny") == "any"
    assert "AF_INET" not in _one(u, "Service", "RestrictAddressFamilies")
    assert "exovoice-config.service" in _one(u, "Unit", "Requires")


@pytest.mark.parametrize("name", ["exovoice-motion.service", "exovoice-voice.service"])
def test_socket_directory_is_group_only(name: str) -> None:
    u = _parse_unit(IMAGE_DIR / "systemd" / name)
    assert _one(u, "Service", "RuntimeDirectory") == "exovoice"
    mode = int(_one(u, "Service", "RuntimeDirectoryMode"), 8)
    assert mode & 0o007 == 0, "others must not reach the intent socket"
    assert mode & 0o070 == 0o070, "the exovoice group (voice process) must reach it"
    # Shared by both units: stopping one must not delete the other's socket.
    assert _one(u, "Service", "RuntimeDirectoryPreserve") == "yes"


def test_voice_unit_is_normal_priority_and_restarts() -> None:
    u = _parse_unit(IMAGE_DIR / "systemd/exovoice-voice.service")
    assert _one(u, "Service", "Restart") == "always"
    assert "CPUSchedulingPolicy" not in u["Service"]
    assert _one(u, "Service", "RestrictRealtime") == "yes"
    assert _one(u, "Service", "CapabilityBoundingSet") == ""
    assert _one(u, "Service", "PrivateNetwork") == "yes"


def test_voice_unit_keeps_one_malloc_arena() -> None:
    # CTranslate2's worker thread would get an arena of its own, 12-14 MB more at peak.
    u = _parse_unit(IMAGE_DIR / "systemd/exovoice-voice.service")
    env = dict(item.partition("=")[::2] for line in u["Service"]["Environment"]
               for item in line.split())
    assert env["MALLOC_ARENA_MAX"] == "1"


def test_config_failure_keeps_motion_stopped_and_signals() -> None:
    cfg = _parse_unit(IMAGE_DIR / "systemd/exovoice-config.service")
    assert _one(cfg, "Service", "Type") == "oneshot"
    assert _one(cfg, "Unit", "OnFailure") == "exovoice-config-fault.service"
    assert "check-config" in _one(cfg, "Service", "ExecStart")
    fault = _parse_unit(IMAGE_DIR / "systemd/exovoice-config-fault.service")
    assert "exovoice-motion.service" in _one(fault, "Unit", "Conflicts")


def test_udev_starts_the_unit_it_names() -> None:
    rules = (UDEV_DIR / "71-exovoice-headset.rules").read_text()
    assert 'SYSTEMD_WANTS}+="exovoice-headset-added.service"' in rules
    assert "exovoice-headset-added.service" in UNIT_NAMES


def test_can_network_is_1_mbit_on_the_udev_name() -> None:
    net = configparser.ConfigParser()
    net.read(IMAGE_DIR / "network/80-exovoice-can.network")
    assert net["CAN"]["BitRate"] == "1000000"
    name = net["Match"]["Name"]
    assert f'NAME="{name}"' in (UDEV_DIR / "72-exovoice-can.rules").read_text()
    assert net["Link"]["RequiredForOnline"] == "no"
    # The motion process opens the same name.
    shipped = tomllib.loads((REPO / "config/exovoice.toml").read_text())
    assert shipped["can"]["channel"] == name
