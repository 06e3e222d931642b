"""Fault injection into a running ``exovoice sim-exo`` over its control socket.

A few lines of JSON over a Unix datagram socket, written here rather than imported from the
simulator so the tests speak the documented protocol (``exovoice sim-fault``'s messages)
as an outside client would.
"""

from __future__ import annotations

import json
import socket
import tempfile
from pathlib import Path
from typing import Any


def control(path: Path, fault: str, timeout_s: float = 10.0, **fields: Any) -> dict[str, Any]:
    """Send ``{"fault": fault, **fields}`` and return the simulator's reply."""
    with tempfile.TemporaryDirectory(prefix="hil-simctl-") as tmp:
        reply_path = str(Path(tmp) / "reply.sock")
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
            sock.bind(reply_path)
            sock.settimeout(timeout_s)
            sock.sendto(json.dumps({"fault": fault, **fields}).encode(), str(path))
            reply = json.loads(sock.recv(65536))
    if not isinstance(reply, dict):
        raise AssertionError(f"simulator replied {reply!r}")
    return reply


def status(path: Path) -> dict[str, Any]:
    reply = control(path, "status")
    assert reply.get("ok"), reply
    return dict(reply["status"])


def answers(path: Path) -> bool:
    """True once the simulator's control socket exists and replies."""
    if not path.exists():
        return False
    try:
        return bool(control(path, "status", timeout_s=2.0).get("ok"))
    except (OSError, ValueError):
        return False
