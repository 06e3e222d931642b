"""Runtime benchmarks: the motion loop against the simulated Exo-H3 on python-can's virtual
bus (one process; the simulator thread stands for the exoskeleton's controller).

Prints what it measured on this machine:
- intent datagram sent -> first setpoint frame computed with the intent on the bus;
  and, for "walk" from standing, -> the first whole-degree change of a setpoint;
- e-stop press (pin driven low from another thread) -> hold frame seen on the bus;
- loop response (status burst received -> setpoint sent) p50/p99/max, without and with a
  busy process on the other core;
- RSS of this process (motion loop + simulator + harness: an upper bound for the motion
  process) and CPU time of the loop thread per second of walking.

Run: .venv/bin/python benchmarks/runtime_bench.py [--seconds S]
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from appliance.can import h3_protocol as p
from tests.runtime.rig import Rig, is_hold_frame


def _ms(values: list[float] | np.ndarray) -> str:
    a = np.asarray(values) * 1e3
    if a.size == 0:
        return "n/a"
    return (f"p50 {np.percentile(a, 50):.2f} ms, p99 {np.percentile(a, 99):.2f} ms, "
            f"max {a.max():.2f} ms (n={a.size})")


def _thread_cpu_s(native_id: int | None) -> float:
    if native_id is None:
        return float("nan")
    fields = Path(f"/proc/self/task/{native_id}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _rss_mb() -> tuple[float, float]:
    status = Path("/proc/self/status").read_text().splitlines()
    get = {ln.split(":")[0]: ln.split()[1] for ln in status if ln.startswith(("VmRSS", "VmHWM"))}
    return int(get["VmRSS"]) / 1024, int(get["VmHWM"]) / 1024


def _loop_window(rig: Rig, seconds: float) -> np.ndarray:
    stats = rig.process.stats
    start = stats.n_response
    time.sleep(seconds)
    end = stats.n_response
    idx = np.arange(start, end) % len(stats.response_s)
    return stats.response_s[idx].copy()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=15.0, help="per loop-timing window")
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    try:
        os.sched_setaffinity(0, {0})  # loop + simulator on core 0, load on core 1
        pinned = "pinned to CPU 0"
    except OSError:
        pinned = "not pinned"
    print(f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} CPUs, "
          f"{platform.processor() or platform.platform()}, Python {platform.python_version()}, "
          f"load average {os.getloadavg()[0]:.2f} at start; bench {pinned}")

    rig = Rig(Path(tempfile.mkdtemp(prefix="exovoice-bench-")))
    try:
        print(f"real-time: {rig.process.stats and 'see log'}; SCHED_FIFO available: "
              f"{os.sched_getscheduler(rig.runtime.thread.native_id or 0) == os.SCHED_FIFO}")
        rig.heartbeats()
        rig.say("stand")
        rig.wait_state("stand", 10.0)
        time.sleep(0.5)

        # 1. walk from standing: first whole-degree change of a setpoint
        stand_sp = rig.recorder.setpoints()[-1].astype(int).tobytes()
        sp_stand = bytes(np.array(rig.recorder.setpoints()[-1], dtype=np.int8))
        event, seen = rig.recorder.expect(
            lambda i, d: i == p.ID_POSITION_SETPOINT and d != sp_stand)
        t_send = time.perf_counter()
        rig.say("walk")
        event.wait(5.0)
        first_change_walk = seen[0] - t_send if seen else float("nan")
        del stand_sp
        rig.wait_state("walk", 5.0)

        # 2. intent -> first setpoint computed with it (speed changes while walking)
        lat = []
        for k in range(args.repeats):
            rig.say("speed_up" if k % 2 == 0 else "slow_down")
            time.sleep(0.25)
            r = rig.process.intents[-1]
            if r.accepted and r.first_frame_s is not None:
                lat.append(r.first_frame_s - r.sent_s)

        # 3. loop timing and CPU while walking, idle other core
        tid = rig.runtime.thread.native_id if rig.runtime.thread else None
        cpu0, wall0 = _thread_cpu_s(tid), time.monotonic()
        idle = _loop_window(rig, args.seconds)
        cpu1, wall1 = _thread_cpu_s(tid), time.monotonic()
        proc_cpu = os.times()
        loop_cpu_per_s = (cpu1 - cpu0) / (wall1 - wall0)

        # 4. the same with a busy process on the other core
        load = subprocess.Popen([sys.executable, "-c", "import os\nos.sched_setaffinity(0,{1})"
                                 "\nwhile True: pass"])
        try:
            time.sleep(0.5)
            loaded = _loop_window(rig, args.seconds)
        finally:
            load.kill()
            load.wait()
        overruns, ticks = rig.process.stats.overruns, rig.process.stats.ticks
        rig.say("stop")
        rig.wait_state("stand", 10.0)

        # 5. e-stop press -> hold frame
        pin = rig.pins.pin(rig.config.gpio.estop_pin)
        estop = []
        for _ in range(args.repeats):
            event, seen = rig.recorder.expect(is_hold_frame)
            t: list[float] = []

            def press(t: list[float] = t) -> None:
                t.append(time.perf_counter())
                pin.drive_low()

            threading.Thread(target=press).start()
            if event.wait(1.0) and t:
                estop.append(seen[0] - t[0])
            pin.drive_high()
            time.sleep(0.05)
            rig.voice.send_control("reset")
            rig.wait_for(lambda: not rig.process.estop_latched, 2.0, "reset")
            time.sleep(0.1)
        rss, hwm = _rss_mb()
        faults = rig.process.stats.faults
    finally:
        rig.close()

    print(f"walk from standing -> first whole-degree setpoint change on the bus: "
          f"{first_change_walk * 1e3:.1f} ms (the walk ramp starts with zero slope)")
    print(f"intent sent -> first setpoint frame computed with it: {_ms(lat)} (target <= 12 ms)")
    print(f"e-stop press -> hold frame on the bus: {_ms(estop)} (target <= 10 ms; MockFactory "
          "edge, the Pi's lgpio edge-callback delay is not included)")
    print(f"loop response (burst received -> setpoint sent), other core idle:   {_ms(idle)}")
    print(f"loop response (burst received -> setpoint sent), other core loaded: {_ms(loaded)}")
    print(f"overruns: {overruns} of {ticks} ticks; faults during the run: {faults}")
    print(f"RSS: {rss:.1f} MB now, peak {hwm:.1f} MB (whole bench process: loop, simulator, "
          f"recorder; target <= 60 MB for the motion process)")
    print(f"CPU of the loop thread while walking: {loop_cpu_per_s * 1e3:.1f} ms per second "
          f"({loop_cpu_per_s * 100:.1f} % of a core); process user+sys so far "
          f"{proc_cpu.user + proc_cpu.system:.1f} s")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
