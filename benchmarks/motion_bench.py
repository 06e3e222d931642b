"""Motion-core benchmarks: control step latency, simulation speed, memory over a long run.

Prints what it measures on this machine. Targets (issue: motion core): control step p99 <=
100 us on CPython here (a Pi 3 is ~10x slower and has a 10 ms period), one simulated hour of
walking >= 200x faster than real time, and no memory growth over that hour.

    .venv/bin/python benchmarks/motion_bench.py [--hours 1.0]
"""

from __future__ import annotations

import argparse
import gc
import os
import time
import tracemalloc

import numpy as np
from machine_info import describe_machine

from appliance.motion.config import load_motion_config
from appliance.motion.controller import MotionController
from appliance.motion.plant import PlantModel


def walking_rig(cfg):
    ctl = MotionController(cfg, np.zeros(6))
    plant = PlantModel(cfg.plant, np.zeros(6))
    assert ctl.handle_intent("walk").accepted
    return ctl, plant


def bench_step(cfg, n: int = 30000) -> dict[str, float]:
    """Time MotionController.step alone (FSM + CPG + trajectories + limits), gc off as in
    the motion process's loop."""
    ctl, plant = walking_rig(cfg)
    samples = np.zeros(n)
    gc.disable()
    try:
        for i in range(n):
            if i == n // 3:
                ctl.handle_intent("speed_up")
            t0 = time.perf_counter_ns()
            tick = ctl.step(plant.angle_deg, plant.velocity_deg_s)
            samples[i] = time.perf_counter_ns() - t0
            plant.step(tick.q_cmd_deg, ctl.dt_s)
    finally:
        gc.enable()
    us = samples[1000:] / 1000.0
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max())}


def rss_kib() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * (os.sysconf("SC_PAGE_SIZE") // 1024)


def bench_hour(cfg, hours: float) -> dict[str, float]:
    """Simulate walking (controller + plant model), with RSS checkpoints (cheap, so they do
    not disturb the timing) and, afterwards, a tracemalloc run over a tenth of the length."""
    ctl, plant = walking_rig(cfg)
    n = int(hours * 3600 / ctl.dt_s)
    rss = []
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for i in range(n):
        tick = ctl.step(plant.angle_deg, plant.velocity_deg_s)
        plant.step(tick.q_cmd_deg, ctl.dt_s)
        if i % (n // 10) == 0:
            rss.append(rss_kib())
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    assert ctl.state == "walk", ctl.state
    offset = abs(ctl.cpg.left_right_offset_error_rad())
    clamps = ctl.limiter.total_clamps
    tracemalloc.start()
    traced = []
    for i in range(n // 10):
        tick = ctl.step(plant.angle_deg, plant.velocity_deg_s)
        plant.step(tick.q_cmd_deg, ctl.dt_s)
        if i % (n // 100) == 0:
            traced.append(tracemalloc.get_traced_memory()[0])
    tracemalloc.stop()
    sim_s = n * ctl.dt_s
    return {"sim_s": sim_s, "wall_s": wall, "cpu_s": cpu, "x_realtime_wall": sim_s / wall,
            "x_realtime_cpu": sim_s / cpu, "rss_first_kib": rss[1], "rss_last_kib": rss[-1],
            "traced_first_b": traced[1], "traced_last_b": traced[-1],
            "offset_error_rad": offset, "clamps": clamps}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=1.0)
    args = ap.parse_args()
    cfg = load_motion_config()
    print(f"machine: {describe_machine()}")
    s = bench_step(cfg)
    print(f"control step (FSM+CPG+trajectories+limits, 6 joints): p50 {s['p50_us']:.1f} us, "
          f"p99 {s['p99_us']:.1f} us, max {s['max_us']:.0f} us  (target p99 <= 100 us)")
    h = bench_hour(cfg, args.hours)
    print(f"simulated {h['sim_s'] / 3600:.2f} h of walking (controller + plant) in "
          f"{h['wall_s']:.1f} s wall / {h['cpu_s']:.1f} s CPU: {h['x_realtime_wall']:.0f}x "
          f"real time (wall), {h['x_realtime_cpu']:.0f}x (CPU)  (target >= 200x)")
    print(f"memory: RSS {h['rss_first_kib']} KiB after 10 % of the run, {h['rss_last_kib']} "
          f"KiB at the end ({h['rss_last_kib'] - h['rss_first_kib']:+d} KiB); Python heap "
          f"(tracemalloc, a further {h['sim_s'] / 36000:.2f} h) "
          f"{h['traced_last_b'] - h['traced_first_b']:+d} bytes")
    print(f"after the run: left-right offset error {h['offset_error_rad']:.1e} rad, "
          f"limiter clamps {h['clamps']}")


if __name__ == "__main__":
    main()
