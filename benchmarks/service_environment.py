"""The environment the appliance's voice service runs with, read from its systemd unit, so
that a benchmark measuring the voice process's memory measures it as deployed
(``MALLOC_ARENA_MAX``, docs/speech.md) and not as a bare ``python`` would run it."""

from __future__ import annotations

import os
import shlex
from pathlib import Path

VOICE_UNIT = Path(__file__).resolve().parent.parent / "image/systemd/exovoice-voice.service"


def voice_service_environment(unit: Path = VOICE_UNIT) -> dict[str, str]:
    """``os.environ`` with every ``Environment=`` assignment of the unit over it."""
    env = dict(os.environ)
    for line in unit.read_text().splitlines():
        if line.startswith("Environment="):
            for item in shlex.split(line.removeprefix("Environment=")):
                key, sep, value = item.partition("=")
                if sep:
                    env[key] = value
    return env
