"""The intent message: what the voice process (or ``exovoice send``) tells the motion process.

One JSON object per Unix datagram, versioned::

    {"v": 1, "type": "intent", "intent": "walk", "seq": 7, "t": 1234.5,
     "confidence": 0.91, "source": "voice"}
    {"v": 1, "type": "heartbeat", "seq": 8, "t": 1235.0, "source": "voice"}
    {"v": 1, "type": "reset", "seq": 1, "t": 1236.0, "source": "caregiver"}

``t`` is the sender's CLOCK_MONOTONIC time in seconds (both processes run on the same Pi,
which has no real-time clock: wall time jumps when NTP syncs, monotonic time does not).

Every datagram is untrusted. ``decode_message`` accepts exactly this schema (no extra keys,
no duplicate keys, exact types, finite numbers, a known intent) and otherwise raises
``MessageRejected`` carrying a short *kind*, so refusals can be counted and logged per kind
rather than per datagram (a flood of garbage must not flood the log or the SD card).
"""

from __future__ import annotations

import json
import logging
import math
import re
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any, Final

PROTOCOL_VERSION: Final = 1

#: The motion core's intents (appliance.motion.controller.MotionController.handle_intent).
KNOWN_INTENTS: Final = frozenset(
    {"stand", "sit", "walk", "stop", "speed_up", "slow_down", "maintain"}
)
MESSAGE_TYPES: Final = ("intent", "heartbeat", "reset")

_COMMON_KEYS: Final = frozenset({"v", "type", "seq", "t", "source"})
_KEYS_BY_TYPE: Final = {
    "intent": _COMMON_KEYS | {"intent", "confidence"},
    "heartbeat": _COMMON_KEYS,
    "reset": _COMMON_KEYS,
}
_SOURCE_RE: Final = re.compile(r"[a-z][a-z0-9_-]{0,31}\Z")
_MAX_SEQ: Final = 2**53
#: How far in the sender's future a stamp may be (clock reads race between processes).
_FUTURE_TOLERANCE_S: Final = 0.1

#: Rejection kinds (the counters' keys).
REJECTION_KINDS: Final = (
    "oversize", "empty", "not_utf8", "not_json", "not_object", "duplicate_key",
    "unknown_field", "missing_field", "bad_version", "bad_type", "bad_field_type",
    "out_of_range", "unknown_intent", "bad_source", "stale", "future", "replayed",
    "low_confidence", "unknown_outcome",
)


class MessageRejected(ValueError):
    """A datagram that is not a valid message; ``kind`` is one of REJECTION_KINDS."""

    def __init__(self, kind: str, detail: str) -> None:
        assert kind in REJECTION_KINDS, kind
        self.kind = kind
        self.detail = detail
        super().__init__(f"{kind}: {detail}")


@dataclass(frozen=True)
class Message:
    """A validated message. ``intent``/``confidence`` are set only for type "intent"."""

    type: str
    seq: int
    t: float
    source: str
    intent: str | None = None
    confidence: float | None = None


def encode_message(message: Message) -> bytes:
    body: dict[str, Any] = {"v": PROTOCOL_VERSION, "type": message.type, "seq": message.seq,
                            "t": message.t, "source": message.source}
    if message.type == "intent":
        body["intent"] = message.intent
        body["confidence"] = message.confidence
    return json.dumps(body, separators=(",", ":"), allow_nan=False).encode()


def make_intent(intent: str, seq: int, source: str, confidence: float = 1.0,
                t: float | None = None) -> Message:
    return Message("intent", seq, time.monotonic() if t is None else t, source, intent,
                   confidence)


def make_control(kind: str, seq: int, source: str, t: float | None = None) -> Message:
    """A heartbeat or reset message."""
    return Message(kind, seq, time.monotonic() if t is None else t, source)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise MessageRejected("duplicate_key", f"key {key[:20]!r} appears twice")
        out[key] = value
    return out


def _no_constants(name: str) -> Any:
    raise MessageRejected("not_json", f"{name} is not a JSON number")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def parse_json_object(data: bytes, max_bytes: int) -> dict[str, Any]:
    """The strict first half of every datagram decoder here (intents, feedback outcomes):
    bounded size, UTF-8, one JSON object, no duplicate keys, no NaN/Infinity."""
    if len(data) > max_bytes:
        raise MessageRejected("oversize", f"{len(data)} bytes > {max_bytes}")
    if not data:
        raise MessageRejected("empty", "zero-length datagram")
    try:
        text = data.decode("utf-8", errors="strict")
    except UnicodeDecodeError:
        raise MessageRejected("not_utf8", "not UTF-8 text") from None
    try:
        body = json.loads(text, object_pairs_hook=_no_duplicates, parse_constant=_no_constants)
    except MessageRejected:
        raise
    except (ValueError, RecursionError):
        raise MessageRejected("not_json", "not a JSON document") from None
    if not isinstance(body, dict):
        raise MessageRejected("not_object", f"top level is {type(body).__name__}")
    return body


def decode_message(data: bytes, max_bytes: int) -> Message:
    """Parse and validate one datagram's bytes (schema only; freshness is checked later)."""
    body = parse_json_object(data, max_bytes)

    kind = body.get("type")
    if "v" not in body:
        raise MessageRejected("missing_field", "no 'v'")
    if not _is_int(body["v"]) or body["v"] != PROTOCOL_VERSION:
        raise MessageRejected("bad_version", f"v must be {PROTOCOL_VERSION}")
    if not isinstance(kind, str) or kind not in _KEYS_BY_TYPE:
        raise MessageRejected("bad_type", "type must be one of " + ", ".join(MESSAGE_TYPES))
    allowed = _KEYS_BY_TYPE[kind]
    extra = set(body) - allowed
    if extra:
        raise MessageRejected("unknown_field", f"unexpected key {sorted(extra)[0][:20]!r}")
    missing = allowed - set(body)
    if missing:
        raise MessageRejected("missing_field", f"no {sorted(missing)[0]!r}")

    seq, t, source = body["seq"], body["t"], body["source"]
    if not _is_int(seq):
        raise MessageRejected("bad_field_type", "seq must be an integer")
    if not 0 <= seq <= _MAX_SEQ:
        raise MessageRejected("out_of_range", "seq out of range")
    if not _is_number(t):
        raise MessageRejected("bad_field_type", "t must be a number")
    t = float(t)
    if not math.isfinite(t) or t < 0:
        raise MessageRejected("out_of_range", "t must be finite and >= 0")
    if not isinstance(source, str):
        raise MessageRejected("bad_field_type", "source must be a string")
    if not _SOURCE_RE.match(source):
        raise MessageRejected("bad_source", "source must match [a-z][a-z0-9_-]{0,31}")

    if kind != "intent":
        return Message(kind, seq, t, source)

    intent, confidence = body["intent"], body["confidence"]
    if not isinstance(intent, str):
        raise MessageRejected("bad_field_type", "intent must be a string")
    if intent not in KNOWN_INTENTS:
        raise MessageRejected("unknown_intent", f"unknown intent {intent[:20]!r}")
    if not _is_number(confidence):
        raise MessageRejected("bad_field_type", "confidence must be a number")
    confidence = float(confidence)
    if not (math.isfinite(confidence) and 0.0 <= confidence <= 1.0):
        raise MessageRejected("out_of_range", "confidence must be within [0, 1]")
    return Message(kind, seq, t, source, intent, confidence)


class FreshnessCheck:
    """Refuses stale, future-dated and replayed messages.

    Per source and message type it remembers the newest accepted stamp; a message not newer
    than that is a replay and is refused. Per type, because one voice process sends
    heartbeats and intents from two threads: a heartbeat stamped just after an intent can
    overtake it on the socket, and must not make the intent look replayed. The stamp, not
    ``seq``, decides: two ``exovoice send`` runs in a row both start at seq 1, but their
    monotonic stamps differ. ``seq`` is for the log
    (gaps show datagrams the sender could not deliver).
    """

    def __init__(self, max_age_s: float, min_confidence: float = 0.0) -> None:
        self.max_age_s = max_age_s
        self.min_confidence = min_confidence
        self._newest: dict[tuple[str, str], float] = {}

    def check(self, message: Message, now_s: float) -> None:
        age = now_s - message.t
        if age > self.max_age_s:
            raise MessageRejected("stale", f"{age:.3f} s old > {self.max_age_s:g} s")
        if age < -_FUTURE_TOLERANCE_S:
            raise MessageRejected("future", f"stamped {-age:.3f} s in the future")
        key = (message.source, message.type)
        last_t = self._newest.get(key)
        if last_t is not None and message.t <= last_t:
            # Not newer than what this source already sent: a replayed datagram.
            raise MessageRejected("replayed", f"seq {message.seq} from {message.source}")
        if (message.confidence is not None
                and message.confidence < self.min_confidence):
            raise MessageRejected("low_confidence",
                                  f"{message.confidence:.2f} < {self.min_confidence:.2f}")
        if len(self._newest) > 64 and key not in self._newest:
            # Bounded memory even if a (permitted) sender invents many source names.
            self._newest.pop(next(iter(self._newest)))
        self._newest[key] = message.t


class RejectionLog:
    """Counts refusals by kind and logs each kind once, then at most once per period.

    The log line says how many of that kind arrived since the last line, so a flood is
    visible without one line per datagram.
    """

    def __init__(self, logger: logging.Logger, period_s: float = 10.0,
                 what: str = "intent socket") -> None:
        self.what = what
        self.counts: Counter[str] = Counter()
        self._logger = logger
        self._period_s = period_s
        self._last_logged: dict[str, float] = {}
        self._unlogged: Counter[str] = Counter()

    def record(self, rejection: MessageRejected, now_s: float | None = None) -> None:
        now = time.monotonic() if now_s is None else now_s
        kind = rejection.kind
        self.counts[kind] += 1
        self._unlogged[kind] += 1
        last = self._last_logged.get(kind)
        if last is None or now - last >= self._period_s:
            n = self._unlogged.pop(kind)
            suffix = "" if last is None else f" ({n} of this kind since the last report)"
            self._logger.warning("%s: refused a message: %s: %s%s", self.what, kind,
                                 rejection.detail, suffix)
            self._last_logged[kind] = now

    @property
    def total(self) -> int:
        return sum(self.counts.values())
