"""vcan interfaces inside the VM, managed with the same commands a person would type.

``modprobe vcan``, ``ip link add dev NAME type vcan``, ``ip link set NAME up|down``: iproute2
and kmod come from the host's root file system, seen read-only inside the guest.
"""

from __future__ import annotations

import itertools
import subprocess
from pathlib import Path

_counter = itertools.count(1)


def _run(*argv: str) -> None:
    done = subprocess.run(argv, capture_output=True, text=True, check=False, timeout=30)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed: {done.stderr.strip()}")


def load_module() -> None:
    _run("modprobe", "vcan")


def exists(name: str) -> bool:
    return Path("/sys/class/net", name).exists()


def create(name: str) -> None:
    if not exists(name):
        _run("ip", "link", "add", "dev", name, "type", "vcan")
    set_up(name)


def set_up(name: str) -> None:
    _run("ip", "link", "set", name, "up")


def set_down(name: str) -> None:
    _run("ip", "link", "set", name, "down")


def delete(name: str) -> None:
    if exists(name):
        _run("ip", "link", "delete", name)


def operstate(name: str) -> str:
    return Path("/sys/class/net", name, "operstate").read_text().strip()


def unused_name() -> str:
    while True:
        name = f"vcan{next(_counter)}"
        if not exists(name):
            return name
