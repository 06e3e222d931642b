"""The ``exovoice`` command line.

Each subsystem contributes its subcommands through a ``register(subparsers)`` function in its
own ``cli`` module, so this file stays a thin dispatcher and importing it stays cheap (heavy
modules such as the speech engines are imported inside the command handlers).
Expected failures (bad config, unreadable file, missing model) exit non-zero with one line on
stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from appliance.settings import ConfigError

# Modules that provide subcommands, in help order.
COMMAND_MODULES: tuple[str, ...] = (
    "appliance.motion.cli",
    "appliance.runtime.cli",
    "appliance.can.cli",
    "appliance.config_check",
    "appliance.speech.cli",
)


class CommandError(RuntimeError):
    """An expected, user-facing failure: printed as one line, exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="exovoice", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        result = args.func(args)
    except (ConfigError, CommandError) as exc:
        print(f"exovoice {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return int(result or 0)


if __name__ == "__main__":
    # Run through the importable module, so that ``except CommandError`` above catches the
    # same class the subcommand modules raise (``python -m`` would otherwise load this file
    # twice, as __main__ and as appliance.cli).
    from appliance import cli as _cli

    sys.exit(_cli.main())
