"""Exo-H3 CAN benchmarks: per-tick cost of the driver's encode+send and of burst decoding,
and the cycle clock driven by the simulated H3, on python-can's in-process virtual bus.

Prints what it measures on this machine (no targets are asserted here; the motion loop's
budget is the 10 ms cycle, and the issue's end-to-end targets are measured by the runtime
benchmarks, which call the same driver). ``DriverStats.last_send_s``/``max_send_s`` give the
same encode+send number from inside a running motion process.

    .venv/bin/python benchmarks/can_bench.py [--seconds 5]
"""

from __future__ import annotations

import argparse
import gc
import time

import can
import numpy as np
from machine_info import describe_machine

from appliance.can import h3_protocol as p
from appliance.can.config import CanConfig
from appliance.can.h3_driver import DriveMode, H3Driver, H3DriverConfig
from appliance.can.h3_simulator import simulator_from_config
from appliance.motion.config import load_motion_config


def stats_us(samples_s: list[float] | np.ndarray) -> str:
    a = np.asarray(samples_s) * 1e6
    return (f"p50 {np.percentile(a, 50):7.1f} us  p99 {np.percentile(a, 99):7.1f} us  "
            f"max {a.max():8.1f} us  (n={a.size})")


def driver_config() -> H3DriverConfig:
    m = load_motion_config()
    return H3DriverConfig.from_configs(CanConfig(), m.limits.min_angle_deg,
                                       m.limits.max_angle_deg)


def bench_encode(n: int) -> None:
    bus = can.Bus(interface="virtual", channel="bench-encode")
    drv = H3Driver(bus, driver_config())
    q = np.array([20.3, 40.7, 5.2, 10.1, 30.4, -3.3])
    samples = []
    for i in range(n):
        t0 = time.perf_counter()
        values = drv.quantize(q + (i % 10) * 0.1)
        assert not isinstance(values, str)
        p.encode_position_setpoint(values)
        samples.append(time.perf_counter() - t0)
    bus.shutdown()
    print(f"quantize+encode frame 72        {stats_us(samples)}")


def bench_send(n: int) -> None:
    channel = "bench-send"
    bus = can.Bus(interface="virtual", channel=channel)
    peer = can.Bus(interface="virtual", channel=channel)  # a listener, as the H3 would be
    drv = H3Driver(bus, driver_config())
    drv.mode = DriveMode.POSITION  # no controller on this bus: measure the send path only
    q = np.array([20.3, 40.7, 5.2, 10.1, 30.4, -3.3])
    samples = []
    for i in range(n):
        t0 = time.perf_counter()
        ok = drv.send_setpoints(q + (i % 10) * 0.1)
        samples.append(time.perf_counter() - t0)
        assert ok
        if i % 256 == 0:
            while peer.recv(0) is not None:
                pass
    bus.shutdown()
    peer.shutdown()
    print(f"send_setpoints (virtual bus)    {stats_us(samples)}")


def bench_decode(n: int) -> None:
    frames = [
        *(p.encode_leg_triplet(i, 10.0, 20.0, 3.0) for i in range(50, 58)),
        p.encode_foot_switches((1, 1, 0, 0), 19.2), p.encode_status(0, 12.34),
    ]
    msgs = [can.Message(arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False)
            for f in frames]
    asm = p.BurstAssembler()
    samples = []
    for _ in range(n):
        t0 = time.perf_counter()
        out = None
        for m in msgs:
            out = asm.add(m, 0.0)
        samples.append(time.perf_counter() - t0)
        assert isinstance(out, p.Feedback)
    print(f"decode+assemble one burst (10)  {stats_us(samples)}")


def bench_cycle(seconds: float) -> None:
    channel = "bench-cycle"
    sim_bus = can.Bus(interface="virtual", channel=channel)
    host_bus = can.Bus(interface="virtual", channel=channel)
    sim = simulator_from_config(sim_bus, "sit")
    sim.start()
    drv = H3Driver(host_bus, driver_config())
    fb = drv.start()
    q = np.array(fb.angles_deg, dtype=float)
    periods, react = [], []
    last = None
    gc.disable()
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            c = drv.wait_cycle()
            if c.feedback is not None and drv.mode is not DriveMode.POSITION:
                drv.enable_position_control()  # benchmark only: resume after a late burst
            if c.feedback is not None and drv.mode is DriveMode.POSITION:
                t_done = time.monotonic()
                if drv.send_setpoints(q):
                    react.append(time.monotonic() - c.feedback.timestamp_s)
                if last is not None:
                    periods.append(t_done - last)
                last = t_done
            else:
                last = None
    finally:
        gc.enable()
        sim.stop()
        drv.close()
        sim_bus.shutdown()
    print(f"burst-clocked cycle period      p50 {np.percentile(periods, 50) * 1e3:6.2f} ms  "
          f"p99 {np.percentile(periods, 99) * 1e3:6.2f} ms  max {max(periods) * 1e3:6.2f} ms  "
          f"(n={len(periods)}, timer cycles {drv.stats.timer_cycles}, "
          f"feedback losses {drv.stats.feedback_losses})")
    print(f"frame 59 received -> frame 72 sent {stats_us(react)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="cycle benchmark duration")
    ap.add_argument("--n", type=int, default=20000, help="samples for the per-call numbers")
    args = ap.parse_args()
    print(f"machine: {describe_machine('python-can ' + can.__version__)}")
    bench_encode(args.n)
    bench_send(args.n)
    bench_decode(args.n // 4)
    bench_cycle(args.seconds)
    # Bus load: a classic data frame with 6 bytes is 44 + 48 = 92 bits before stuffing, at
    # most 92 + 19 = 111 bits with worst-case stuffing. Per 10 ms: 10 feedback + 1 setpoint.
    bits = 11 * 111 * 100
    print(f"bus load at 1 Mbit/s (10 status + 1 setpoint frame per cycle, worst-case "
          f"stuffing): {bits / 1e3:.0f} kbit/s = {bits / 1e6 * 100:.1f} %")


if __name__ == "__main__":
    main()
