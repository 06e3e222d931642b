"""Outcomes from the motion process to the voice process: one small JSON datagram each.

    {"v": 1, "type": "outcome", "outcome": "accepted.walk", "seq": 3, "t": 1234.5}

``t`` is the motion process's CLOCK_MONOTONIC time of the decision, so the voice process can
measure decision -> sound. A separate socket, bound by the voice process (the intent socket
is bound by the motion process, and a datagram socket receives only where it is bound): each
direction has one owner, and the voice process's absence costs the motion process one failed,
non-blocking ``sendto`` per outcome, counted and logged as a condition, never a wait.

The voice process treats every datagram as untrusted, like the motion process does intents:
strict schema, a known outcome, not stale (an "already standing" from 5 s ago confuses more
than silence), not replayed.
"""

from __future__ import annotations

import json
import logging
import math
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from appliance.condition_log import ConditionLog
from appliance.feedback.outcomes import OUTCOMES
from appliance.runtime.intent_protocol import (
    PROTOCOL_VERSION,
    MessageRejected,
    RejectionLog,
    parse_json_object,
)
from appliance.runtime.intent_socket import bind_datagram_socket, close_bound_socket

log = logging.getLogger(__name__)

MAX_BYTES: Final = 256
#: An outcome older than this when it arrives is not played.
MAX_AGE_S: Final = 2.0
_KEYS: Final = frozenset({"v", "type", "outcome", "seq", "t"})


@dataclass(frozen=True)
class OutcomeMessage:
    outcome: str
    seq: int
    t: float  # sender's monotonic time of the decision


def encode_outcome(message: OutcomeMessage) -> bytes:
    return json.dumps({"v": PROTOCOL_VERSION, "type": "outcome", "outcome": message.outcome,
                       "seq": message.seq, "t": message.t}, separators=(",", ":")).encode()


def decode_outcome(data: bytes) -> OutcomeMessage:
    body = parse_json_object(data, MAX_BYTES)
    if body.get("v") != PROTOCOL_VERSION or isinstance(body.get("v"), bool):
        raise MessageRejected("bad_version", f"v must be {PROTOCOL_VERSION}")
    if body.get("type") != "outcome":
        raise MessageRejected("bad_type", "type must be outcome")
    extra, missing = set(body) - _KEYS, _KEYS - set(body)
    if extra:
        raise MessageRejected("unknown_field", f"unexpected key {sorted(extra)[0][:20]!r}")
    if missing:
        raise MessageRejected("missing_field", f"no {sorted(missing)[0]!r}")
    outcome, seq, t = body["outcome"], body["seq"], body["t"]
    if not isinstance(outcome, str):
        raise MessageRejected("bad_field_type", "outcome must be a string")
    if outcome not in OUTCOMES:
        raise MessageRejected("unknown_outcome", f"unknown outcome {outcome[:30]!r}")
    if not isinstance(seq, int) or isinstance(seq, bool) or not 0 <= seq <= 2**53:
        raise MessageRejected("bad_field_type", "seq must be an integer >= 0")
    if not isinstance(t, int | float) or isinstance(t, bool):
        raise MessageRejected("bad_field_type", "t must be a number")
    if not math.isfinite(t) or t < 0:
        raise MessageRejected("out_of_range", "t must be finite and >= 0")
    return OutcomeMessage(outcome, seq, float(t))


class OutcomeSender:
    """The motion process's end: unbound, non-blocking; ``send`` never raises or waits."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.sent = 0
        self.failed = 0
        self._seq = 0
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._down = ConditionLog(log, f"feedback to {self.path} not delivered (voice process "
                                  "not listening): the wearer hears no confirmations")

    def send(self, outcome: str, t: float) -> bool:
        self._seq += 1
        try:
            self._sock.sendto(encode_outcome(OutcomeMessage(outcome, self._seq, t)),
                              str(self.path))
        except OSError as exc:  # ENOENT, ECONNREFUSED, EAGAIN (queue full), EACCES
            self.failed += 1
            self._down.failing(exc)
            return False
        self.sent += 1
        self._down.cleared("the voice process listens again")
        return True

    def close(self) -> None:
        self._sock.close()


class OutcomeReceiver:
    """The voice process's end: bound 0660; ``receive`` waits at most ``timeout_s``."""

    def __init__(self, path: Path, group: str = "") -> None:
        self.path = Path(path)
        self.rejections = RejectionLog(log, what="feedback socket")
        self._newest = (-1.0, -1)  # (t, seq): outcomes of one tick share their t
        self._sock = bind_datagram_socket(self.path, group)

    def receive(self, timeout_s: float) -> OutcomeMessage | None:
        """The next valid, fresh outcome, or None when none came in time (or it was refused)."""
        self._sock.settimeout(timeout_s)
        try:
            data = self._sock.recv(MAX_BYTES + 1)
        except (TimeoutError, BlockingIOError):
            return None
        except OSError as exc:
            log.error("feedback socket: receive failed: %s", exc)
            return None
        return self.accept(data, time.monotonic())

    def accept(self, data: bytes, now_s: float) -> OutcomeMessage | None:
        try:
            msg = decode_outcome(data)
            age = now_s - msg.t
            if age > MAX_AGE_S:
                raise MessageRejected("stale", f"{age:.2f} s old > {MAX_AGE_S:g} s")
            if age < -0.1:
                raise MessageRejected("future", f"stamped {-age:.3f} s in the future")
            if (msg.t, msg.seq) <= self._newest:
                raise MessageRejected("replayed", f"seq {msg.seq}")
        except MessageRejected as rejection:
            self.rejections.record(rejection, now_s)
            return None
        self._newest = (msg.t, msg.seq)
        return msg

    def close(self) -> None:
        close_bound_socket(self._sock, self.path)
