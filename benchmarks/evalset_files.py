"""The evaluation set's manifest as the benchmarks that read it expect it, and the one
message they give when it has not been made (``make speech-evalset`` is not part of ``make
test``, so a fresh clone has none)."""

from __future__ import annotations

import sys
from pathlib import Path


def require_manifest(path: Path, what: str = "") -> Path:
    """``path`` when it is a file; otherwise exit with status 2 saying how to make it.
    ``what`` names the part of the set ("the tune split") in the message."""
    if not path.is_file():
        part = f" ({what})" if what else ""
        print(f"no manifest at {path}{part}: run `make speech-evalset` first", file=sys.stderr)
        raise SystemExit(2)
    return path
