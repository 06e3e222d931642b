"""Subcommands of the running appliance: ``motion``, ``voice``, ``demo``, ``send``, ``reset``
and ``plot``. Heavy imports (python-can, gpiozero, matplotlib, the speech engines) happen
inside the handlers so ``exovoice --help`` stays fast."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from appliance.runtime.intent_protocol import KNOWN_INTENTS


def _socket_path(args: argparse.Namespace) -> Path:
    if args.socket:
        return Path(args.socket)
    from appliance.runtime.config import load_runtime_config

    return load_runtime_config(args.config).socket_path


def _send(args: argparse.Namespace, kind: str) -> int:
    from appliance.cli import CommandError
    from appliance.runtime.intent_socket import IntentSender, describe_send_error

    path = _socket_path(args)
    with IntentSender(path, source=args.source) as sender:
        try:
            if kind == "intent":
                msg = sender.send_intent(args.intent, confidence=1.0)
            else:
                msg = sender.send_control(kind)
        except OSError as exc:
            raise CommandError(describe_send_error(path, exc)) from None
    what = msg.intent if kind == "intent" else kind
    print(f"sent {what} to {path} (the motion process logs whether it was accepted)")
    return 0


def cmd_send(args: argparse.Namespace) -> int:
    return _send(args, "intent")


def cmd_reset(args: argparse.Namespace) -> int:
    return _send(args, "reset")


def _add_socket_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--socket", metavar="PATH", help="intent socket (default: runtime.socket_path)")
    p.add_argument("--config", metavar="FILE", help="appliance config (default: shipped)")
    p.add_argument("--source", default="caregiver", help="sender name in the message")


def register(sub: Any) -> None:
    p = sub.add_parser("send", help="send one intent to the motion process",
                       description="Send one intent over the intent socket (tests, a caregiver).")
    p.add_argument("intent", choices=sorted(KNOWN_INTENTS), metavar="INTENT",
                   help="one of: " + ", ".join(sorted(KNOWN_INTENTS)))
    _add_socket_options(p)
    p.set_defaults(func=cmd_send)

    p = sub.add_parser("reset", help="clear a latched fault or e-stop (never starts motion)",
                       description="Ask the motion process to clear a latched fault or e-stop. "
                       "It re-reads the posture and holds it; it never starts a motion.")
    _add_socket_options(p)
    p.set_defaults(func=cmd_reset)
