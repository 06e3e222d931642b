"""Run a command inside a small QEMU VM whose kernel has SocketCAN (vcan).

The host kernel has no vcan, so the hardware-in-the-loop tests run in a guest: Debian's stock
amd64 kernel (``hil.kernel``), a busybox initramfs (``hil.initramfs``) and the host's own root
file system shared read-only over virtio-9p with a tmpfs overlay. The project, its venv and
the host's tools (``ip``, ``candump``) therefore exist inside at the same paths, and a command
runs there exactly as it would on the host, only on a kernel with vcan.

Usage::

    python -m hil.vm prepare            # fetch the kernel, build the initramfs
    python -m hil.vm run -- CMD ARGS... # boot, run CMD in the project directory, exit with its code

The command's output arrives on the serial console (streamed to stdout); its exit code comes
back through QEMU's ``isa-debug-exit`` port and, exactly, through a file on the job share.
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from hil.initramfs import DEBUG_EXIT_PORT, build_initramfs
from hil.kernel import GuestKernel, ensure_kernel
from hil.prerequisites import VmUnavailable, find_qemu, find_static_busybox, kvm_usable

PROJECT_DIR = Path(__file__).resolve().parents[1]
DEFAULT_CACHE_DIR = PROJECT_DIR / "hil" / ".cache"
COMMAND_STARTED_MARKER = "hil-vm: command started"
# Variables that the guest command inherits from the host (anything else is left behind).
INHERITED_ENV = ("PATH", "LANG", "LC_ALL", "CI", "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")


class VmError(RuntimeError):
    """The VM ran but did not report an exit code (kernel panic, timeout, init failure)."""


CLOCKS = ("virtual", "host")


@dataclass(frozen=True)
class VmSettings:
    """Size and clock of the guest.

    ``clock="virtual"`` (the default under software emulation) runs QEMU with
    ``-icount shift=0,sleep=off``: guest time advances by one nanosecond per executed
    instruction (a single 1 GHz, one-instruction-per-cycle CPU) and jumps ahead when the
    guest is idle. Why: with the host clock, a busy build machine deschedules QEMU for 100 ms
    and more, which the guest sees as time passing, so a 100 Hz loop misses its feedback
    deadline for reasons that have nothing to do with the code under test. In virtual time
    the loops' timing depends only on the instructions they execute: deterministic, and with
    Python about 3x slower than on the host instead of ~15x. The price: each host I/O (a 9p
    file read) costs up to the next timer deadline of guest time, so cold process starts
    look slow inside; use generous start timeouts. ``clock="host"`` uses multi-threaded TCG
    on ``cpus`` vCPUs in real time (and KVM when usable).
    """

    memory_mib: int = 2048
    cpus: int = 2
    timeout_s: float = 900.0
    clock: str = "virtual"

    def __post_init__(self) -> None:
        if not 256 <= self.memory_mib <= 16384:
            raise ValueError(f"memory_mib {self.memory_mib} outside 256..16384")
        if not 1 <= self.cpus <= 8:
            raise ValueError(f"cpus {self.cpus} outside 1..8")
        if self.timeout_s <= 0:
            raise ValueError("timeout_s must be positive")
        if self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {CLOCKS}")


@dataclass(frozen=True)
class PreparedVm:
    """Everything needed to boot: found or built once per process, reused by every run."""

    qemu: Path
    kernel: GuestKernel
    initramfs: Path
    use_kvm: bool


@dataclass(frozen=True)
class VmResult:
    exit_code: int
    console: str
    boot_s: float | None  # QEMU start -> guest command started (None if it never started)
    wall_s: float  # QEMU start -> QEMU exited
    job_dir: Path = field(repr=False)


def prepare(cache_dir: Path = DEFAULT_CACHE_DIR) -> PreparedVm:
    """Find QEMU and busybox, fetch the kernel if needed, build the initramfs if needed.

    Raises VmUnavailable with a one-line reason when a prerequisite is missing.
    """
    qemu = find_qemu()
    busybox = find_static_busybox()
    kernel = ensure_kernel(cache_dir)
    initramfs = build_initramfs(kernel, busybox, cache_dir)
    return PreparedVm(qemu, kernel, initramfs, kvm_usable())


def qemu_argv(vm: PreparedVm, job_dir: Path, settings: VmSettings) -> list[str]:
    cpus = settings.cpus
    if vm.use_kvm:
        accel = ["-accel", "kvm", "-cpu", "host"]
    elif settings.clock == "virtual":
        # icount needs single-threaded TCG; a second vCPU would only share the same clock.
        cpus = 1
        accel = ["-accel", "tcg", "-icount", "shift=0,sleep=off,align=off", "-cpu", "max"]
    else:
        # -cpu max: the venv's numpy needs x86-64-v2 or newer, which the default qemu64 lacks.
        accel = ["-accel", "tcg,thread=multi", "-cpu", "max"]
    # With the virtual clock an idle guest jumps to its next timer deadline, and a guest
    # waiting for a host I/O (a 9p read) is idle: without a periodic tick that deadline can
    # be a test's 30 s timeout, which would then expire at once. nohz=off keeps the 4 ms tick,
    # so no wait for I/O can cost more than 4 ms of guest time.
    tick = ["nohz=off"] if settings.clock == "virtual" and not vm.use_kvm else []
    cmdline = " ".join(
        [
            *tick,
            "console=ttyS0",
            "quiet",
            "loglevel=3",
            "panic=-1",
            "mitigations=off",
            f"hil.job={job_dir}",
            f"hil.modules={vm.kernel.modules_dir}",
            f"hil.project={PROJECT_DIR}",
        ]
    )
    # The unpacked ELF boots through PVH, skipping the slow in-guest decompression.
    boot_image = vm.kernel.vmlinux if vm.kernel.vmlinux.is_file() else vm.kernel.vmlinuz
    return [
        str(vm.qemu),
        "-nodefaults",
        "-no-user-config",
        "-no-reboot",
        *accel,
        "-m", str(settings.memory_mib),
        "-smp", str(cpus),
        "-kernel", str(boot_image),
        "-initrd", str(vm.initramfs),
        "-append", cmdline,
        "-display", "none",
        "-monitor", "none",
        "-serial", "stdio",
        "-nic", "none",
        "-device", f"isa-debug-exit,iobase={DEBUG_EXIT_PORT:#x},iosize=0x04",
        "-fsdev", "local,id=hostroot,path=/,security_model=none,readonly=on,multidevs=remap",
        "-device", "virtio-9p-pci,fsdev=hostroot,mount_tag=hostroot",
        "-fsdev", f"local,id=hostjob,path={job_dir},security_model=none",
        "-device", "virtio-9p-pci,fsdev=hostjob,mount_tag=hostjob",
    ]  # fmt: skip


def command_script(argv: Sequence[str], cwd: Path, env: Mapping[str, str]) -> str:
    exports = "\n".join(f"export {k}={shlex.quote(v)}" for k, v in sorted(env.items()))
    return (
        "#!/bin/sh\n"
        f"{exports}\n"
        f"echo {shlex.quote(COMMAND_STARTED_MARKER)}\n"
        f"cd {shlex.quote(str(cwd))} || exit 125\n"
        f"exec {shlex.join(argv)}\n"
    )


def guest_env(extra: Mapping[str, str] | None = None) -> dict[str, str]:
    env = {k: os.environ[k] for k in INHERITED_ENV if k in os.environ}
    env.setdefault("PATH", "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin")
    env.update(HOME="/root", TERM="dumb", PYTHONUNBUFFERED="1", EXOVOICE_IN_VM="1")
    env.setdefault("LANG", "C.UTF-8")
    if extra:
        env.update(extra)
    return env


def _pump(stream: TextIO, sink: list[str], echo: TextIO | None, started: list[float]) -> None:
    for line in stream:
        clean = line.replace("\r", "")
        sink.append(clean)
        if not started and COMMAND_STARTED_MARKER in clean:
            started.append(time.monotonic())
        if echo is not None:
            echo.write(clean)
            echo.flush()


def run_in_vm(
    argv: Sequence[str],
    *,
    vm: PreparedVm | None = None,
    cwd: Path = PROJECT_DIR,
    env: Mapping[str, str] | None = None,
    settings: VmSettings | None = None,
    job_dir: Path | None = None,
    echo: TextIO | None = None,
) -> VmResult:
    """Boot the VM, run ``argv`` in ``cwd`` inside it, and return its exit code and output.

    ``job_dir`` (created if missing) is writable from inside at the same path: a command
    writes its results there (e.g. ``--junitxml``). Raises VmError when the guest never
    reports an exit code.
    """
    if not argv:
        raise ValueError("no command to run")
    vm = vm or prepare()
    settings = settings or VmSettings()
    if job_dir is None:
        job_dir = Path(tempfile.mkdtemp(prefix="exovoice-hil-"))
    job_dir = job_dir.resolve()
    job_dir.mkdir(parents=True, exist_ok=True)
    for path in (job_dir, cwd.resolve(), vm.kernel.modules_dir):
        if any(c.isspace() for c in str(path)):
            raise ValueError(f"path with white space cannot go on the kernel command line: {path}")
    (job_dir / "exit_code").unlink(missing_ok=True)
    script = job_dir / "command.sh"
    script.write_text(command_script(argv, cwd.resolve(), guest_env(env)))

    started_at = time.monotonic()
    proc = subprocess.Popen(
        qemu_argv(vm, job_dir, settings),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        errors="replace",
    )
    lines: list[str] = []
    command_started: list[float] = []
    assert proc.stdout is not None
    reader = threading.Thread(
        target=_pump, args=(proc.stdout, lines, echo, command_started), daemon=True
    )
    reader.start()
    try:
        status = proc.wait(timeout=settings.timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        reader.join(timeout=5)
        tail = "".join(lines[-20:])
        raise VmError(
            f"VM timed out after {settings.timeout_s:.0f} s; console tail:\n{tail}"
        ) from None
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(timeout=5)
    wall_s = time.monotonic() - started_at
    console = "".join(lines)
    exit_file = job_dir / "exit_code"
    if exit_file.is_file() and exit_file.read_text().strip().isdigit():
        exit_code = int(exit_file.read_text().strip())
    elif status % 2 == 1:  # isa-debug-exit: status = (value << 1) | 1
        exit_code = status >> 1
    else:
        tail = "".join(lines[-30:])
        raise VmError(f"VM exited with status {status} without an exit code; console:\n{tail}")
    boot_s = command_started[0] - started_at if command_started else None
    return VmResult(exit_code, console, boot_s, wall_s, job_dir)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.vm", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="action", required=True)
    sub.add_parser("prepare", help="fetch the kernel and build the initramfs")
    run = sub.add_parser("run", help="boot the VM and run a command in the project directory")
    run.add_argument("--timeout-s", type=float, default=VmSettings.timeout_s)
    run.add_argument("--memory-mib", type=int, default=VmSettings.memory_mib)
    run.add_argument("--cpus", type=int, default=VmSettings.cpus)
    run.add_argument("--clock", choices=CLOCKS, default=VmSettings.clock,
                     help="virtual: instruction-counted guest time (default); host: real time")
    run.add_argument("--job-dir", type=Path, default=None, help="writable share (default: temp)")
    run.add_argument("command", nargs=argparse.REMAINDER, help="-- CMD ARGS...")
    args = parser.parse_args(argv)
    try:
        vm = prepare()
    except VmUnavailable as exc:
        print(f"hil.vm: VM unavailable: {exc}", file=sys.stderr)
        return 3
    if args.action == "prepare":
        accel = "KVM" if vm.use_kvm else "TCG (software emulation)"
        print(f"kernel {vm.kernel.version}: {vm.kernel.vmlinuz}")
        print(f"initramfs: {vm.initramfs}")
        print(f"accelerator: {accel}")
        return 0
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("run needs a command after --")
    settings = VmSettings(args.memory_mib, args.cpus, args.timeout_s, args.clock)
    temp = args.job_dir is None
    job_dir = args.job_dir or Path(tempfile.mkdtemp(prefix="exovoice-hil-"))
    try:
        result = run_in_vm(command, vm=vm, settings=settings, job_dir=job_dir, echo=sys.stdout)
    except VmError as exc:
        print(f"hil.vm: {exc}", file=sys.stderr)
        return 4
    finally:
        if temp:
            shutil.rmtree(job_dir, ignore_errors=True)
    boot = f"{result.boot_s:.1f} s" if result.boot_s is not None else "n/a"
    print(
        f"hil.vm: exit {result.exit_code}, boot {boot}, total {result.wall_s:.1f} s",
        file=sys.stderr,
    )
    return result.exit_code


if __name__ == "__main__":
    sys.exit(main())
