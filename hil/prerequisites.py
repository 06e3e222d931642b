"""What the vcan VM needs from the host, and a clear message when something is missing.

The HIL suite is skipped (loudly) on a developer machine without QEMU, but under CI
(``CI=true``) a missing prerequisite is a failure: a green CI run must mean the HIL tests ran.
"""

from __future__ import annotations

import os
import shutil
import struct
from pathlib import Path

QEMU_BINARY = "qemu-system-x86_64"
# Debian's busybox-static installs here; the dynamically linked `busybox` package too, which is
# why the binary is checked for a program interpreter before it goes into the initramfs.
BUSYBOX_CANDIDATES = ("/bin/busybox", "/usr/bin/busybox")

PT_INTERP = 3


class VmUnavailable(RuntimeError):
    """A prerequisite of the VM is missing; the message says which and how to install it."""


def running_under_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in {"1", "true", "yes"}


def find_qemu() -> Path:
    path = shutil.which(QEMU_BINARY)
    if not path:
        raise VmUnavailable(f"{QEMU_BINARY} not found (apt: qemu-system-x86)")
    return Path(path)


def is_static_elf(path: Path) -> bool:
    """True for an ELF64 executable without a PT_INTERP segment (no dynamic loader needed).

    The initramfs has no libc, so a dynamically linked busybox would fail with a bare
    "not found" at boot; checking here turns that into a readable message.
    """
    with path.open("rb") as fh:
        header = fh.read(64)
        if len(header) < 64 or header[:4] != b"\x7fELF" or header[4] != 2:
            return False
        phoff = struct.unpack_from("<Q", header, 32)[0]
        phentsize, phnum = struct.unpack_from("<HH", header, 54)
        fh.seek(phoff)
        table = fh.read(phentsize * phnum)
    for i in range(phnum):
        (p_type,) = struct.unpack_from("<I", table, i * phentsize)
        if p_type == PT_INTERP:
            return False
    return True


def find_static_busybox() -> Path:
    for candidate in BUSYBOX_CANDIDATES:
        path = Path(candidate)
        if path.is_file() and is_static_elf(path.resolve()):
            return path.resolve()
    raise VmUnavailable("no statically linked busybox found (apt: busybox-static)")


def kvm_usable() -> bool:
    """KVM only when the CPU advertises vmx/svm AND /dev/kvm opens.

    On this build machine /dev/kvm exists but the CPU flags are absent and a stock kernel
    does not boot under it, so the device node alone is not trusted.
    """
    try:
        cpuinfo = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    flags: set[str] = set()
    for line in cpuinfo.splitlines():
        if line.startswith("flags"):
            flags.update(line.partition(":")[2].split())
    if not flags & {"vmx", "svm"}:
        return False
    try:
        fd = os.open("/dev/kvm", os.O_RDWR | os.O_CLOEXEC)
    except OSError:
        return False
    os.close(fd)
    return True
