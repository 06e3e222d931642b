"""``exovoice simulate`` and ``exovoice fsm-diagram``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from appliance.cli import CommandError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="run a scripted session against the plant model")
    p.add_argument("--script", required=True,
                   help='intents at times in seconds, e.g. "0:stand 5:walk 35:stop"')
    p.add_argument("--duration", type=float, required=True, help="seconds to simulate")
    p.add_argument("--out", required=True, help="CSV file, one row per control tick")
    p.add_argument("--plot", help="PNG file with the paper-style figure")
    p.add_argument("--config", help="config file (default: the shipped config)")
    p.add_argument("--profile", help="trajectory profile name or .toml path")
    p.set_defaults(func=_simulate)

    d = sub.add_parser("fsm-diagram", help="print the motion state diagram (Mermaid)")
    d.set_defaults(func=_diagram)


def _simulate(args: argparse.Namespace) -> int:
    from appliance.motion.config import load_motion_config
    from appliance.motion.simulate import ScriptError, parse_script, simulate, write_csv

    if not 0 < args.duration <= 24 * 3600:
        raise CommandError("--duration must be between 0 and 86400 s")
    try:
        script = parse_script(args.script)
    except ScriptError as exc:
        raise CommandError(str(exc)) from None
    cfg = load_motion_config(args.config, profile=args.profile)
    result = simulate(cfg, script, args.duration)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_csv(result, out)
    if args.plot:
        from appliance.motion.plot import plot_run

        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        plot_run(result.t_s, result.q_des_deg, result.q_meas_deg,
                 [(t, intent) for t, intent, _ in result.events], args.plot,
                 title=f"exovoice simulate ({cfg.profile.name})")
    for t, intent, outcome in result.events:
        print(f"{t:7.2f} s  {intent:<10} {outcome}")
    print("states:", " -> ".join(f"{s}@{t:.2f}s" for t, s, _ in result.transitions))
    print("limiter:", json.dumps(result.limiter_report))
    print(f"wrote {out}" + (f" and {args.plot}" if args.plot else ""))
    return 0


def _diagram(args: argparse.Namespace) -> int:
    from appliance.motion.fsm import state_diagram_mermaid

    print(state_diagram_mermaid())
    return 0
