"""``exovoice sim-exo`` (a simulated Exo-H3 on a CAN bus) and ``exovoice sim-fault``."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import threading
from typing import Any

from appliance.cli import CommandError

log = logging.getLogger(__name__)


def register(sub: Any) -> None:
    sim = sub.add_parser("sim-exo", help="run a simulated Exo-H3 main controller on a CAN bus")
    sim.add_argument("--channel", required=True, help="CAN channel (vcan0, can0, or a name "
                     "for the in-process virtual bus)")
    sim.add_argument("--interface", default="socketcan", choices=("socketcan", "virtual"),
                     help="python-can interface (default socketcan)")
    sim.add_argument("--posture", default="sit", choices=("sit", "stand"),
                     help="the wearer's posture at power-on (default sit)")
    sim.add_argument("--config", default=None, help="appliance config file (plant, timeouts)")
    sim.add_argument("--control", default=None, metavar="SOCKET",
                     help="Unix datagram socket for fault injection (see sim-fault)")
    sim.add_argument("--duration", type=float, default=None, metavar="S",
                     help="stop after S seconds (default: run until SIGTERM/SIGINT)")
    sim.set_defaults(func=_sim_exo)

    fault = sub.add_parser("sim-fault", help="inject a fault into a running sim-exo")
    fault.add_argument("--control", required=True, metavar="SOCKET")
    fault.add_argument("fault", choices=("drop_feedback", "restore_feedback", "freeze_joint",
                                         "unfreeze_joint", "joint_failure", "exo_state",
                                         "battery", "malformed", "clear", "status"))
    fault.add_argument("--joint", default=None, help="rh rk ra lh lk la")
    fault.add_argument("--duration", type=float, default=None, metavar="S")
    fault.add_argument("--battery-v", type=float, default=None)
    fault.add_argument("--exo-state", type=int, default=None)
    fault.add_argument("--kind", default=None, help="malformed frame kind")
    fault.add_argument("--count", type=int, default=None)
    fault.set_defaults(func=_sim_fault)


def _sim_exo(args: argparse.Namespace) -> int:
    import can

    from appliance.can.h3_simulator import ControlServer, simulator_from_config

    try:
        bus = can.Bus(interface=args.interface, channel=args.channel)
    except (can.CanError, OSError, ValueError) as exc:
        raise CommandError(f"cannot open {args.interface} channel {args.channel}: {exc}"
                           ) from None
    stop = threading.Event()
    server = None
    try:
        sim = simulator_from_config(bus, args.posture, args.config)
        if args.control:
            server = ControlServer(sim, args.control)
            server.start()
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
        if args.duration is not None:
            threading.Timer(args.duration, stop.set).start()
        log.warning("simulated H3 on %s %s, posture %s", args.interface, args.channel,
                    args.posture)
        sim.run(stop)
        print(json.dumps(sim.snapshot()))
    finally:
        if server is not None:
            server.close()
        bus.shutdown()
    return 0


def _sim_fault(args: argparse.Namespace) -> int:
    from appliance.can.h3_simulator import send_control

    message: dict[str, Any] = {"fault": args.fault}
    for key, value in (("joint", args.joint), ("duration_s", args.duration),
                       ("battery_v", args.battery_v), ("exo_state", args.exo_state),
                       ("kind", args.kind), ("count", args.count)):
        if value is not None:
            message[key] = value
    try:
        reply = send_control(args.control, message)
    except (OSError, ValueError) as exc:
        raise CommandError(f"simulator at {args.control}: {exc}") from None
    print(json.dumps(reply))
    if not reply.get("ok"):
        raise CommandError(str(reply.get("error")))
    return 0
