"""A copy of the shipped ``config/exovoice.toml`` with only what the VM needs changed.

The HIL tests run the appliance with its real configuration; the copy differs only in
where things live (the private vcan interface, the intent socket and run log in the test's
temporary directory, the profile by absolute path) and in that the GPIO panel is off (the VM
has no GPIO chip). Each changed line is replaced in place, so comments and every other value
stay exactly as shipped.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from pathlib import Path

from hil.suite import PROJECT_DIR

SHIPPED_CONFIG = PROJECT_DIR / "config" / "exovoice.toml"
_HEADER = re.compile(r"^\s*\[([A-Za-z0-9_.]+)\]")
_KEY = re.compile(r"^(\s*)([A-Za-z0-9_]+)(\s*=\s*)")

Value = str | bool | int | float


def toml_value(value: Value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


def patched_config_text(text: str, changes: Mapping[str, Value]) -> str:
    """Replace ``table.key = value`` lines; every change must hit exactly one existing line."""
    pending = dict(changes)
    table = ""
    out = []
    for line in text.splitlines():
        header = _HEADER.match(line)
        if header:
            table = header.group(1)
        key = _KEY.match(line)
        dotted = f"{table}.{key.group(2)}" if key else ""
        if key and dotted in pending:
            line = f"{key.group(1)}{key.group(2)}{key.group(3)}{toml_value(pending.pop(dotted))}"
        out.append(line)
    if pending:
        raise KeyError(f"not in the shipped config: {', '.join(sorted(pending))}")
    patched = "\n".join(out) + "\n"
    tomllib.loads(patched)  # still valid TOML
    return patched


def write_vm_config(directory: Path, channel: str, **extra: Value) -> Path:
    """The shipped config, relocated for one HIL rig; ``extra`` maps "table.key" to a value."""
    changes: dict[str, Value] = {
        "can.interface": "socketcan",
        "can.channel": channel,
        "runtime.socket_path": str(directory / "intent.sock"),
        "runtime.run_log_path": str(directory / "run.log"),
        "gpio.enabled": False,
        "motion.profile": str(PROJECT_DIR / "config" / "profiles" / "h3_default.toml"),
    }
    changes.update({k.replace("__", "."): v for k, v in extra.items()})
    path = directory / "exovoice.toml"
    path.write_text(patched_config_text(SHIPPED_CONFIG.read_text(), changes))
    return path
