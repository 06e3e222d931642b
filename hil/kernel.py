"""The guest kernel: Debian's stock ``linux-image-<version>-amd64``, unpacked, never installed.

Why this kernel: the host's kernel has no SocketCAN, and Debian's generic amd64 kernel ships
vcan, can-raw, can-bcm, 9p and overlayfs as modules (the ``cloud`` flavour has no CAN at all).
The package is fetched with ``apt-get download`` and unpacked with ``dpkg-deb -x`` into
``hil/.cache/``, so the build machine's own boot setup is never touched. The package carries
no ``modules.dep`` (depmod runs at install time), so we run ``depmod -b`` on the unpacked tree.
"""

from __future__ import annotations

import lzma
import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from hil.prerequisites import VmUnavailable

# The metapackage that names the current generic kernel; never the cloud flavour.
KERNEL_METAPACKAGE = "linux-image-amd64"
KERNEL_PACKAGE_RE = re.compile(r"^linux-image-(\d+\.\d+\.\d+-\d+)-amd64$")


@dataclass(frozen=True)
class GuestKernel:
    """An unpacked kernel: the image to boot and its module tree (with modules.dep)."""

    version: str  # uname -r inside the guest, e.g. "6.1.0-58-amd64"
    vmlinuz: Path
    modules_dir: Path  # .../lib/modules/<version>

    def module_path(self, relative: str) -> Path:
        return self.modules_dir / relative

    @property
    def vmlinux(self) -> Path:
        return self.vmlinuz.with_name(self.vmlinuz.name.replace("vmlinuz", "vmlinux", 1))


XZ_MAGIC = b"\xfd7zXZ\x00"


def extract_vmlinux(vmlinuz: Path, target: Path) -> bool:
    """Unpack the ELF kernel from an xz-compressed bzImage; False if it is not one.

    Why: under software emulation the kernel's own xz decompressor takes ~5 s of the boot,
    while Python's lzma does it once, on the host, in about a second. QEMU boots the ELF
    directly through its PVH entry point (Debian builds with CONFIG_PVH=y).
    """
    data = vmlinuz.read_bytes()
    start = data.find(XZ_MAGIC)
    while start >= 0:
        try:
            elf = lzma.LZMADecompressor(lzma.FORMAT_XZ).decompress(data[start:])
        except lzma.LZMAError:
            elf = b""
        if elf[:4] == b"\x7fELF":
            partial = target.with_suffix(".partial")
            partial.write_bytes(elf)
            partial.rename(target)
            return True
        start = data.find(XZ_MAGIC, start + 1)
    return False


def _run(argv: list[str], cwd: Path | None = None) -> str:
    try:
        done = subprocess.run(
            argv, cwd=cwd, capture_output=True, text=True, check=False, timeout=600
        )
    except FileNotFoundError:
        raise VmUnavailable(f"`{argv[0]}` not found (needed to fetch the guest kernel)") from None
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
        raise VmUnavailable(f"`{' '.join(argv)}` failed: {' | '.join(tail)}")
    return done.stdout


def resolve_kernel_package() -> str:
    """The concrete package behind ``linux-image-amd64`` (``EXOVOICE_HIL_KERNEL`` overrides)."""
    override = os.environ.get("EXOVOICE_HIL_KERNEL")
    if override:
        if not KERNEL_PACKAGE_RE.match(override):
            raise VmUnavailable(f"EXOVOICE_HIL_KERNEL={override!r} is not linux-image-X-amd64")
        return override
    out = _run(["apt-cache", "depends", KERNEL_METAPACKAGE])
    for line in out.splitlines():
        name = line.strip().removeprefix("Depends:").strip()
        if KERNEL_PACKAGE_RE.match(name):
            return name
    raise VmUnavailable(
        f"apt knows no package behind {KERNEL_METAPACKAGE} (run `apt-get update` first)"
    )


def _unpacked(cache_dir: Path) -> list[GuestKernel]:
    found = []
    for root in sorted((cache_dir / "kernel").glob("linux-image-*-amd64")):
        match = KERNEL_PACKAGE_RE.match(root.name)
        if not match:
            continue
        version = f"{match.group(1)}-amd64"
        vmlinuz = root / "boot" / f"vmlinuz-{version}"
        modules = root / "lib" / "modules" / version
        if vmlinuz.is_file() and (modules / "modules.dep").is_file():
            found.append(GuestKernel(version, vmlinuz, modules))
    return found


def _depmod(root: Path, version: str) -> None:
    if shutil.which("depmod"):
        _run(["depmod", "-b", str(root), version])
    elif shutil.which("busybox"):
        _run(["busybox", "depmod", "-b", str(root), version])
    else:
        raise VmUnavailable("neither kmod's depmod nor busybox found (apt: kmod)")


def ensure_kernel(cache_dir: Path) -> GuestKernel:
    """Return an unpacked kernel from the cache, fetching and unpacking it if there is none.

    A kernel already in the cache is used as is (the suite runs offline once prepared);
    delete ``hil/.cache/kernel`` to pick up a newer Debian kernel.
    """
    wanted = os.environ.get("EXOVOICE_HIL_KERNEL")
    for kernel in _unpacked(cache_dir):
        if not wanted or kernel.vmlinuz.parents[1].name == wanted:
            if not kernel.vmlinux.is_file():
                extract_vmlinux(kernel.vmlinuz, kernel.vmlinux)
            return kernel
    package = resolve_kernel_package()
    debs = cache_dir / "deb"
    debs.mkdir(parents=True, exist_ok=True)
    existing = sorted(debs.glob(f"{package}_*_amd64.deb"))
    if not existing:
        _run(["apt-get", "download", "-q", package], cwd=debs)
        existing = sorted(debs.glob(f"{package}_*_amd64.deb"))
    if not existing:
        raise VmUnavailable(f"apt-get download {package} produced no .deb in {debs}")
    target = cache_dir / "kernel" / package
    partial = target.with_name(target.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    _run(["dpkg-deb", "-x", str(existing[-1]), str(partial)])
    match = KERNEL_PACKAGE_RE.match(package)
    assert match is not None  # resolve_kernel_package only returns matching names
    version = f"{match.group(1)}-amd64"
    _depmod(partial, version)
    extract_vmlinux(
        partial / "boot" / f"vmlinuz-{version}", partial / "boot" / f"vmlinux-{version}"
    )
    shutil.rmtree(target, ignore_errors=True)
    partial.rename(target)
    for kernel in _unpacked(cache_dir):
        if kernel.version == version:
            return kernel
    raise VmUnavailable(f"{package} unpacked to {target} but has no vmlinuz or modules")
