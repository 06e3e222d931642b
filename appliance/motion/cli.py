"""``exovoice simulate`` and ``exovoice fsm-diagram``."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from appliance.cli import CommandError
from appliance.motion.plot import PLOT_SUFFIXES


def _help_epilog() -> str:
    from appliance.motion.config import available_profiles
    from appliance.motion.fsm import INTENTS

    return (f"intents: {', '.join(INTENTS)}. "
            f"profiles (--profile): {', '.join(available_profiles()) or 'none found'}, or a "
            "path to a .toml file. Times are seconds from the start, in time order. "
            "Example: exovoice simulate --script "
            '"0:stand 5:walk 15:speed_up 35:stop 42:sit" --duration 50 --out run.csv '
            "--plot run.png")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate", help="run a scripted session against the plant model",
        description="Run the motion controller (FSM, CPG, trajectories, limits) against the "
                    "plant model, applying each intent on the first tick at or after its "
                    "time; write one CSV row per 10 ms tick and, with --plot, the figure.",
        epilog=_help_epilog())
    p.add_argument("--script", required=True,
                   help='intents at times in seconds, e.g. "0:stand 5:walk 35:stop"')
    p.add_argument("--duration", type=float, required=True,
                   help="seconds to simulate (more than 0, at most 86400)")
    p.add_argument("--out", required=True,
                   help="CSV file, one row per control tick (its folder must exist)")
    p.add_argument("--plot", help=f"figure file ({', '.join(PLOT_SUFFIXES)})")
    p.add_argument("--config", help="config file (default: the shipped config)")
    p.add_argument("--profile", help="trajectory profile name or .toml path")
    p.set_defaults(func=_simulate)

    d = sub.add_parser(
        "fsm-diagram", help="print the motion state diagram (Mermaid)",
        description="Print the motion state machine (states, intents and guards) as Mermaid "
                    "stateDiagram-v2 text, generated from the machine itself. Render it by "
                    "pasting it into https://mermaid.live, inside a ```mermaid block on GitHub "
                    "or GitLab, or with mermaid-cli: exovoice fsm-diagram > fsm.mmd && "
                    "mmdc -i fsm.mmd -o fsm.svg.")
    d.set_defaults(func=_diagram)


def check_output_path(option: str, text: str, suffixes: tuple[str, ...] = ()) -> Path:
    """Refuse, before any work is done, an output path that could not be written: a folder,
    a missing folder (never created silently), a parent that is a file, a wrong suffix."""
    path = Path(text)
    if suffixes and path.suffix.lower() not in suffixes:
        raise CommandError(f"{option} {text}: the file must end in {', '.join(suffixes)}")
    if path.is_dir():
        raise CommandError(f"{option} {text}: is a folder; give a file name")
    parent = path.parent
    if not parent.exists():
        raise CommandError(f"{option} {text}: folder {parent} does not exist (create it first)")
    if not parent.is_dir():
        raise CommandError(f"{option} {text}: {parent} is not a folder")
    if not os.access(parent, os.W_OK):
        raise CommandError(f"{option} {text}: folder {parent} is not writable")
    if path.exists() and not os.access(path, os.W_OK):
        raise CommandError(f"{option} {text}: the file exists and is not writable")
    return path


def _simulate(args: argparse.Namespace) -> int:
    from appliance.motion.config import load_motion_config
    from appliance.motion.plot import PlotEvent, plot_run
    from appliance.motion.simulate import (
        ScriptError,
        check_script_fits,
        parse_script,
        simulate,
        write_csv,
    )

    if not 0 < args.duration <= 24 * 3600:
        raise CommandError(f"--duration {args.duration:g}: must be more than 0 s and at most "
                           "86400 s (one day)")
    try:
        script = parse_script(args.script, args.duration)
    except ScriptError as exc:
        raise CommandError(str(exc)) from None
    out = check_output_path("--out", args.out)
    plot = check_output_path("--plot", args.plot, PLOT_SUFFIXES) if args.plot else None
    if plot is not None and plot.resolve() == out.resolve():
        raise CommandError("--plot and --out name the same file")
    cfg = load_motion_config(args.config, profile=args.profile)
    try:
        check_script_fits(script, args.duration, cfg.control_period_s)
    except ScriptError as exc:
        raise CommandError(str(exc)) from None
    result = simulate(cfg, script, args.duration)
    try:
        write_csv(result, out)
        if plot is not None:
            events = [PlotEvent(t, intent, refused=outcome.startswith("refused"))
                      for t, intent, outcome in result.events]
            plot_run(result.t_s, result.q_des_deg, result.q_meas_deg, events, plot,
                     title=f"exovoice simulate ({cfg.profile.name})", states=result.state,
                     omega_rad_s=result.omega, r=result.r)
    except OSError as exc:  # a full disk, a file that went read-only meanwhile, /proc
        raise CommandError(f"cannot write {exc.filename or out}: {exc.strerror or exc}"
                           ) from None
    for t, intent, outcome in result.events:
        print(f"{t:7.2f} s  {intent:<10} {outcome}")
    print("states:", " -> ".join(f"{s}@{t:.2f}s" for t, s, _ in result.transitions))
    print("limiter:", json.dumps(result.limiter_report))
    print(f"wrote {out}" + (f" and {plot}" if plot else ""))
    return 0


def _diagram(args: argparse.Namespace) -> int:
    from appliance.motion.fsm import state_diagram_mermaid

    print(state_diagram_mermaid())
    return 0
