"""Benchmarks that need SocketCAN, measured inside the vcan VM (hil/vm.py).

Prints, for this machine:
* VM boot time (QEMU start -> guest command running) and the cost of a trivial run;
* vcan frame latency, python-can socketcan send -> receive on another socket (p50/p99/max);
* 100 Hz loop lateness of a Python timer loop in the VM (p50/p99/max), idle and with a
  CPU-bound process beside it (the virtual-clock VM has one vCPU);
* intent sent -> first changed position setpoint on the bus, with the real ``exovoice
  sim-exo`` and ``exovoice motion`` on vcan (target on the Pi: <= 12 ms).

Numbers from inside the VM are in its instruction-counted time base (docs/hil.md: a 1 GHz,
one-instruction-per-cycle CPU), so they show what the code costs, deterministically; they
are not a statement about the Pi's real-time kernel.

    .venv/bin/python benchmarks/hil_vcan_bench.py [--seconds 10] [--intents 6]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PROJECT_DIR = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT_DIR))


def machine() -> str:
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}"


def pct(values_s: list[float]) -> str:
    a = np.asarray(values_s) * 1e3
    return (f"p50 {np.percentile(a, 50):.2f} ms, p99 {np.percentile(a, 99):.2f} ms, "
            f"max {a.max():.2f} ms (n={a.size})")


# ---- inside the VM -----------------------------------------------------------------------
def vcan_latency(channel: str, n: int) -> list[float]:
    import can

    tx = can.Bus(interface="socketcan", channel=channel)
    rx = can.Bus(interface="socketcan", channel=channel)
    out = []
    try:
        for i in range(n):
            t0 = time.perf_counter()
            tx.send(can.Message(arbitration_id=72, data=[i & 0xFF] * 6, is_extended_id=False))
            msg = rx.recv(timeout=2.0)
            if msg is not None:
                out.append(time.perf_counter() - t0)
    finally:
        tx.shutdown()
        rx.shutdown()
    return out


def loop_lateness(seconds: float, period_s: float = 0.01) -> list[float]:
    late = []
    next_t = time.monotonic() + period_s
    end = next_t + seconds
    while next_t < end:
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        late.append(max(0.0, time.monotonic() - next_t))
        next_t += period_s
    return late


def intent_to_setpoint(channel: str, intents: int, tmp: Path) -> list[float]:
    """Send alternating stand/sit; time from the send to the first 72 frame that differs."""
    import can

    from appliance.runtime.intent_socket import IntentSender
    from hil.inside import simctl
    from hil.inside.appconfig import write_vm_config
    from hil.inside.processes import START_TIMEOUT_S, ExovoiceProcess, wait_for
    from hil.inside.runlog import read_run_log

    cfg = write_vm_config(tmp, channel, runtime__feedback_timeout_s=0.1,
                          can__sim_setpoint_timeout_s=0.4)
    sim = ExovoiceProcess("sim-exo", ["sim-exo", "--channel", channel, "--config", str(cfg),
                                      "--control", str(tmp / "sim.sock")], tmp / "sim.log")
    motion = None
    bus = can.Bus(interface="socketcan", channel=channel,
                  can_filters=[{"can_id": 72, "can_mask": 0x7FF, "extended": False}])
    out: list[float] = []
    try:
        wait_for(lambda: simctl.answers(tmp / "sim.sock"), START_TIMEOUT_S, "sim", watch=[sim])
        motion = ExovoiceProcess("motion", ["motion", "--config", str(cfg)], tmp / "motion.log")
        wait_for(lambda: read_run_log(tmp / "run.log").ticks, START_TIMEOUT_S, "motion loop",
                 poll_s=0.2, watch=[sim, motion])
        sender = IntentSender(tmp / "intent.sock", source="caregiver")
        for i in range(intents):
            intent = "stand" if i % 2 == 0 else "sit"
            target = "stand" if intent == "stand" else "sit"
            while bus.recv(timeout=0) is not None:
                pass
            last = bus.recv(timeout=2.0)
            if last is None:
                raise RuntimeError("no setpoints on the bus")
            # kernel receive stamps are CLOCK_REALTIME: stamp the send on the same clock
            t_send = time.time()
            sender.send_intent(intent)
            while True:
                msg = bus.recv(timeout=5.0)
                if msg is None:
                    raise RuntimeError(f"no setpoint change after {intent}")
                if bytes(msg.data) != bytes(last.data):
                    out.append(msg.timestamp - t_send)
                    break
                last = msg
            wait_for(lambda t=target: read_run_log(tmp / "run.log").last_state() == t, 60,
                     f"state {target}", poll_s=0.2, watch=[sim, motion])
        sender.close()
    finally:
        bus.shutdown()
        for proc in (motion, sim):
            if proc is not None:
                proc.stop()
    return out


def inside(seconds: float, intents: int) -> int:
    from hil.inside import vcan

    vcan.load_module()
    vcan.create("vcan0")
    print(f"guest: {machine()}, kernel {os.uname().release}")
    print(f"vcan socketcan send -> receive: {pct(vcan_latency('vcan0', 500))}")
    print(f"100 Hz timer loop lateness, idle: {pct(loop_lateness(seconds))}")
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        print("100 Hz timer loop lateness, a CPU-bound process beside it: "
              f"{pct(loop_lateness(seconds))}")
    finally:
        burner.kill()
        burner.wait()
    from appliance.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    if "motion" not in (sub.choices or {}):
        print("intent -> first changed setpoint: not measured (no `exovoice motion`)")
        return 0
    with tempfile.TemporaryDirectory(prefix="hil-bench-") as tmp:
        lat = intent_to_setpoint("vcan0", intents, Path(tmp))
    print(f"intent sent -> first changed setpoint on vcan (sim-exo + motion): {pct(lat)}")
    return 0


# ---- on the host -------------------------------------------------------------------------
def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="per lateness run")
    parser.add_argument("--intents", type=int, default=6)
    parser.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inside:
        return inside(args.seconds, args.intents)

    from hil.prerequisites import VmUnavailable
    from hil.vm import VmError, prepare, run_in_vm

    print(f"host: {machine()}")
    try:
        vm = prepare()
    except VmUnavailable as exc:
        print(f"vcan VM unavailable, nothing measured: {exc}")
        return 0
    print(f"accelerator: {'KVM' if vm.use_kvm else 'TCG (software emulation)'}, "
          f"kernel {vm.kernel.version}")
    boots, totals = [], []
    for _ in range(3):
        r = run_in_vm(["true"], vm=vm)
        if r.boot_s is not None:
            boots.append(r.boot_s)
        totals.append(r.wall_s)
    print(f"VM boot -> command: {min(boots):.2f} s best, {np.mean(boots):.2f} s mean of 3; "
          f"whole `true` run {np.mean(totals):.2f} s")
    try:
        r = run_in_vm([sys.executable, str(Path(__file__).resolve()), "--inside",
                       "--seconds", str(args.seconds), "--intents", str(args.intents)],
                      vm=vm, echo=sys.stdout)
    except VmError as exc:
        print(f"VM run failed: {exc}")
        return 1
    return r.exit_code


if __name__ == "__main__":
    sys.exit(main())
