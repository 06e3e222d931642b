"""The intent message schema: exactly the documented messages are accepted."""

from __future__ import annotations

import json
import logging

import pytest

from appliance.runtime.intent_protocol import (
    KNOWN_INTENTS,
    FreshnessCheck,
    Message,
    MessageRejected,
    RejectionLog,
    decode_message,
    encode_message,
    make_control,
    make_intent,
)

CAP = 512


def _body(**overrides: object) -> dict[str, object]:
    body: dict[str, object] = {"v": 1, "type": "intent", "intent": "walk", "seq": 3, "t": 10.0,
                               "confidence": 0.9, "source": "voice"}
    body.update(overrides)
    return body


def _kind(data: bytes) -> str:
    with pytest.raises(MessageRejected) as info:
        decode_message(data, CAP)
    return info.value.kind


@pytest.mark.parametrize("intent", sorted(KNOWN_INTENTS))
def test_every_known_intent_round_trips(intent: str) -> None:
    msg = make_intent(intent, seq=5, source="voice", confidence=0.75, t=12.5)
    assert decode_message(encode_message(msg), CAP) == msg


@pytest.mark.parametrize("kind", ["heartbeat", "reset"])
def test_control_messages_round_trip(kind: str) -> None:
    msg = make_control(kind, seq=1, source="caregiver", t=3.0)
    decoded = decode_message(encode_message(msg), CAP)
    assert decoded == msg
    assert decoded.intent is None


@pytest.mark.parametrize(
    ("data", "kind"),
    [
        (b"", "empty"),
        (b"x" * (CAP + 1), "oversize"),
        (b"\xff\xfe{}", "not_utf8"),
        (b"{\"v\":1,", "not_json"),
        (b"[1,2]", "not_object"),
        (b'{"v":1,"v":1}', "duplicate_key"),
        (b'{"v":1,"type":"intent","intent":"walk","seq":1,"t":NaN,"confidence":1,'
         b'"source":"voice"}', "not_json"),
        (b'{"v":1,"type":"intent","intent":"walk","seq":1,"t":Infinity,"confidence":1,'
         b'"source":"voice"}', "not_json"),
    ],
)
def test_malformed_bytes_are_refused_by_kind(data: bytes, kind: str) -> None:
    assert _kind(data) == kind


def test_deep_nesting_is_refused_not_a_crash() -> None:
    with pytest.raises(MessageRejected) as info:
        decode_message(b"[" * 50_000 + b"]" * 50_000, max_bytes=200_000)
    assert info.value.kind == "not_json"


@pytest.mark.parametrize(
    ("overrides", "kind"),
    [
        ({"v": 2}, "bad_version"),
        ({"v": True}, "bad_version"),
        ({"v": "1"}, "bad_version"),
        ({"type": "motion"}, "bad_type"),
        ({"type": None}, "bad_type"),
        ({"extra": 1}, "unknown_field"),
        ({"intent": "jump"}, "unknown_intent"),
        ({"intent": "WALK"}, "unknown_intent"),
        ({"intent": 3}, "bad_field_type"),
        ({"seq": 1.0}, "bad_field_type"),
        ({"seq": True}, "bad_field_type"),
        ({"seq": -1}, "out_of_range"),
        ({"seq": 2**60}, "out_of_range"),
        ({"t": "now"}, "bad_field_type"),
        ({"t": -1.0}, "out_of_range"),
        ({"t": 1e400}, "out_of_range"),  # json parses 1e400 as inf
        ({"confidence": 1.5}, "out_of_range"),
        ({"confidence": -0.1}, "out_of_range"),
        ({"confidence": False}, "bad_field_type"),
        ({"source": "Voice"}, "bad_source"),
        ({"source": ""}, "bad_source"),
        ({"source": "v" * 40}, "bad_source"),
        ({"source": 7}, "bad_field_type"),
    ],
)
def test_wrong_fields_are_refused_by_kind(overrides: dict[str, object], kind: str) -> None:
    body = _body(**overrides)
    text = json.dumps(body)
    if overrides.get("t") == 1e400:
        text = text.replace("Infinity", "1e400")
    assert _kind(text.encode()) == kind


def test_missing_fields_and_intent_fields_on_heartbeat_are_refused() -> None:
    body = _body()
    del body["confidence"]
    assert _kind(json.dumps(body).encode()) == "missing_field"
    heartbeat = _body(type="heartbeat")  # still carries intent/confidence
    assert _kind(json.dumps(heartbeat).encode()) == "unknown_field"
    assert _kind(json.dumps({"type": "intent"}).encode()) == "missing_field"


def test_freshness_refuses_stale_future_and_replayed() -> None:
    check = FreshnessCheck(max_age_s=1.0)
    fresh = Message("intent", 1, 100.0, "voice", "walk", 1.0)
    check.check(fresh, now_s=100.2)
    with pytest.raises(MessageRejected, match="replayed"):
        check.check(fresh, now_s=100.3)
    with pytest.raises(MessageRejected, match="stale"):
        check.check(Message("intent", 2, 98.0, "voice", "walk", 1.0), now_s=100.3)
    with pytest.raises(MessageRejected, match="future"):
        check.check(Message("intent", 3, 101.0, "voice", "walk", 1.0), now_s=100.3)
    # An older stamp with a new seq is still a replay.
    with pytest.raises(MessageRejected, match="replayed"):
        check.check(Message("intent", 9, 99.9, "voice", "walk", 1.0), now_s=100.3)
    # A restarted sender (seq from 1 again, later stamp) is accepted.
    check.check(Message("heartbeat", 1, 100.25, "voice"), now_s=100.3)
    # Sources are independent.
    check.check(Message("intent", 1, 100.95, "caregiver", "stop", 1.0), now_s=101.0)


def test_low_confidence_is_refused_when_configured() -> None:
    check = FreshnessCheck(max_age_s=1.0, min_confidence=0.6)
    with pytest.raises(MessageRejected, match="low_confidence"):
        check.check(Message("intent", 1, 10.0, "voice", "walk", 0.5), now_s=10.0)
    check.check(Message("intent", 2, 10.01, "voice", "walk", 0.7), now_s=10.02)


def test_rejection_log_counts_every_refusal_but_logs_each_kind_rarely(
    caplog: pytest.LogCaptureFixture,
) -> None:
    rl = RejectionLog(logging.getLogger("test.rejections"), period_s=10.0)
    with caplog.at_level(logging.WARNING, logger="test.rejections"):
        for i in range(1000):
            rl.record(MessageRejected("not_json", "x"), now_s=i * 0.001)
        rl.record(MessageRejected("oversize", "y"), now_s=1.0)
        rl.record(MessageRejected("not_json", "x"), now_s=12.0)
    assert rl.counts == {"not_json": 1001, "oversize": 1}
    assert rl.total == 1002
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 3, lines
    assert "1000 of this kind since the last report" in lines[2]


def test_heartbeat_overtaking_an_intent_does_not_make_it_a_replay() -> None:
    """The voice process stamps an intent, its heartbeat thread stamps a heartbeat just after,
    and the heartbeat reaches the socket first: the intent must still be accepted, while a
    true replay of the intent is refused."""
    from appliance.runtime.intent_protocol import (
        FreshnessCheck,
        MessageRejected,
        make_control,
        make_intent,
    )

    check = FreshnessCheck(max_age_s=1.0)
    intent = make_intent("stop", 1, "voice", 0.9, t=100.00)
    heartbeat = make_control("heartbeat", 2, "voice", t=100.01)
    check.check(heartbeat, 100.02)
    check.check(intent, 100.02)  # accepted
    try:
        check.check(intent, 100.03)
    except MessageRejected as exc:
        assert exc.kind == "replayed"
    else:
        raise AssertionError("a replayed intent was accepted")
