"""The guest's initramfs: a static busybox, the kernel modules the VM needs, and ``/init``.

``/init`` loads the modules, mounts the host's root read-only over virtio-9p with a tmpfs
overlay on top (so ``/work/main/.venv/bin/python`` works inside at the same path and nothing
the guest writes reaches the host), mounts a small writable 9p share for the job (its command
script, results, exit code), runs the command in a chroot of that overlay, and hands the exit
code back through QEMU's ``isa-debug-exit`` port.

The cpio archive (``newc``) is written here in Python, so building it needs neither ``cpio``
nor root: device nodes are entries in the archive and the kernel creates them on unpacking.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import os
import stat
from collections.abc import Iterable
from pathlib import Path

from hil.kernel import GuestKernel
from hil.prerequisites import VmUnavailable

# The VM's needs: the host root over 9p, the overlay, and SocketCAN (vcan, raw and BCM sockets).
# Dependencies (netfs, fscache, virtio_ring, can-dev, ...) come from modules.dep.
GUEST_MODULES: tuple[str, ...] = (
    "virtio_pci",
    "9pnet_virtio",
    "9p",
    "overlay",
    "can",
    "can-raw",
    "can-bcm",
    "can-dev",
    "vcan",
)

# The port QEMU's isa-debug-exit device listens on (qemu exits with status (value << 1) | 1).
DEBUG_EXIT_PORT = 0xF4

INIT_SCRIPT = r"""#!/bin/busybox sh
# exovoice HIL guest init. Everything here runs as PID 1 inside the VM.
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev

say() { echo "hil-init: $*" > /dev/console; }
finish() {
    rc=$1
    [ "$rc" -gt 127 ] && code=127 || code=$rc
    say "exit $rc"
    sync
    printf "\\$(printf %o "$code")" | dd of=/dev/port bs=1 seek=@PORT@ count=1 2>/dev/null
    poweroff -f
}

for m in $(cat /modules/order); do
    insmod "/modules/$m" 2>/dev/console || say "insmod $m failed"
done

for word in $(cat /proc/cmdline); do
    case "$word" in
        hil.job=*) JOB="${word#hil.job=}" ;;
        hil.modules=*) MODULES="${word#hil.modules=}" ;;
        hil.project=*) PROJECT="${word#hil.project=}" ;;
    esac
done
KVER=$(uname -r)
mkdir -p /mnt/lower /mnt/rw /mnt/root
mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=512000,cache=loose hostroot /mnt/lower \
    || { say "cannot mount the host root over 9p"; finish 120; }
mount -t tmpfs -o mode=0755 tmpfs /mnt/rw
mkdir -p /mnt/rw/upper /mnt/rw/work
mount -t overlay overlay -o lowerdir=/mnt/lower,upperdir=/mnt/rw/upper,workdir=/mnt/rw/work \
    /mnt/root || { say "cannot mount the overlay"; finish 121; }
R=/mnt/root
mount -t proc proc $R/proc
mount -t sysfs sysfs $R/sys
mount -t devtmpfs devtmpfs $R/dev
mkdir -p $R/dev/pts $R/dev/shm
mount -t devpts devpts $R/dev/pts
# the checkout may live under /tmp or /run (CI clones anywhere): keep it visible, writable
# through the overlay, above the fresh tmpfs mounts
if [ -n "$PROJECT" ]; then mkdir -p /mnt/project; mount --bind "$R$PROJECT" /mnt/project; fi
mount -t tmpfs tmpfs $R/dev/shm
mount -t tmpfs tmpfs $R/tmp
mount -t tmpfs tmpfs $R/run
if [ -n "$PROJECT" ]; then mkdir -p "$R$PROJECT"; mount --bind /mnt/project "$R$PROJECT"; fi
mkdir -p "$R$JOB" "$R/lib/modules/$KVER"
mount -t 9p -o trans=virtio,version=9p2000.L,msize=512000,cache=none hostjob "$R$JOB" \
    || { say "cannot mount the job share"; finish 122; }
mount --bind "/mnt/lower$MODULES" "$R/lib/modules/$KVER"
hostname exovoice-hil
ip link set lo up
chroot $R /bin/sh "$JOB/command.sh" < /dev/null > /dev/console 2>&1
rc=$?
echo "$rc" > "$R$JOB/exit_code"
finish $rc
"""


def render_init_script() -> str:
    return INIT_SCRIPT.replace("@PORT@", str(DEBUG_EXIT_PORT))


def parse_modules_dep(text: str) -> dict[str, list[str]]:
    """modules.dep lines ``kernel/a.ko: kernel/b.ko kernel/c.ko`` -> {path: [deps]}."""
    deps: dict[str, list[str]] = {}
    for line in text.splitlines():
        target, sep, rest = line.partition(":")
        if sep:
            deps[target.strip()] = rest.split()
    return deps


def module_name(path: str) -> str:
    """``kernel/net/can/can-raw.ko`` -> ``can_raw`` (the kernel treats - and _ alike)."""
    return Path(path).name.removesuffix(".ko").replace("-", "_")


def resolve_load_order(deps: dict[str, list[str]], wanted: Iterable[str]) -> list[str]:
    """The module files to insmod, dependencies first, each once.

    modules.dep lists a module's full dependency closure ordered so that loading it from the
    end backwards satisfies every symbol; a depth-first walk over that keeps the order right
    even when two wanted modules share dependencies.
    """
    by_name = {module_name(path): path for path in deps}
    order: list[str] = []

    def visit(path: str) -> None:
        if path in order:
            return
        for dep in reversed(deps.get(path, [])):
            visit(dep)
        order.append(path)

    for name in wanted:
        path = by_name.get(name.replace("-", "_"))
        if path is None:
            raise VmUnavailable(f"kernel module {name} not in modules.dep (wrong kernel flavour?)")
        visit(path)
    return order


class NewcArchive:
    """A minimal writer of the cpio ``newc`` format the kernel unpacks as its initramfs."""

    def __init__(self) -> None:
        self._out = io.BytesIO()
        self._ino = 1

    def _entry(
        self, name: str, mode: int, data: bytes = b"", rdev: tuple[int, int] = (0, 0)
    ) -> None:
        # ino, mode, uid, gid, nlink, mtime, filesize, devmajor, devminor, rdevmajor,
        # rdevminor, namesize (with NUL), check
        fields = [
            self._ino, mode, 0, 0, 1, 0, len(data), 0, 0, rdev[0], rdev[1], len(name) + 1, 0,
        ]  # fmt: skip
        self._ino += 1
        header = b"070701" + b"".join(f"{f:08x}".encode() for f in fields)
        self._out.write(header + name.encode() + b"\0")
        self._pad()
        self._out.write(data)
        self._pad()

    def _pad(self) -> None:
        self._out.write(b"\0" * (-self._out.tell() % 4))

    def directory(self, name: str) -> None:
        self._entry(name, stat.S_IFDIR | 0o755)

    def file(self, name: str, data: bytes, mode: int = 0o644) -> None:
        self._entry(name, stat.S_IFREG | mode, data)

    def char_device(self, name: str, major: int, minor: int) -> None:
        self._entry(name, stat.S_IFCHR | 0o600, rdev=(major, minor))

    def finish(self) -> bytes:
        self._entry("TRAILER!!!", 0)
        return self._out.getvalue()


def build_initramfs(kernel: GuestKernel, busybox: Path, cache_dir: Path) -> Path:
    """Build (or reuse) the gzip'd initramfs for this kernel, busybox and init script."""
    deps = parse_modules_dep((kernel.modules_dir / "modules.dep").read_text())
    order = resolve_load_order(deps, GUEST_MODULES)
    init = render_init_script().encode()
    busybox_bytes = busybox.read_bytes()
    digest = hashlib.sha256(init + busybox_bytes + "\n".join(order).encode())
    digest.update(kernel.version.encode())
    target = cache_dir / f"initramfs-{kernel.version}-{digest.hexdigest()[:12]}.cpio.gz"
    if target.is_file():
        return target

    archive = NewcArchive()
    for d in ("bin", "dev", "proc", "sys", "mnt", "tmp", "modules"):
        archive.directory(d)
    archive.char_device("dev/console", 5, 1)
    archive.char_device("dev/null", 1, 3)
    archive.file("bin/busybox", busybox_bytes, 0o755)
    archive.file("init", init, 0o755)
    names = []
    for path in order:
        name = Path(path).name
        archive.file(f"modules/{name}", kernel.module_path(path).read_bytes())
        names.append(name)
    archive.file("modules/order", ("\n".join(names) + "\n").encode())

    cache_dir.mkdir(parents=True, exist_ok=True)
    partial = target.with_suffix(".partial")
    partial.write_bytes(gzip.compress(archive.finish(), compresslevel=1))
    os.replace(partial, target)
    for stale in cache_dir.glob(f"initramfs-{kernel.version}-*.cpio.gz"):
        if stale != target:
            stale.unlink(missing_ok=True)
    return target
