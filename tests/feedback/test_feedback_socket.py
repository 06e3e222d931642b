"""Outcomes over the real Unix datagram socket; every datagram untrusted."""

from __future__ import annotations

import logging
import os
import stat
import time
from pathlib import Path

import pytest

from appliance.feedback.feedback_socket import (
    OutcomeMessage,
    OutcomeReceiver,
    OutcomeSender,
    decode_outcome,
    encode_outcome,
)
from appliance.runtime.intent_protocol import MessageRejected


def test_round_trip_and_socket_mode(tmp_path: Path) -> None:
    rx = OutcomeReceiver(tmp_path / "fb.sock")
    tx = OutcomeSender(tmp_path / "fb.sock")
    try:
        assert stat.S_IMODE(os.stat(tmp_path / "fb.sock").st_mode) == 0o660
        t = time.monotonic()
        assert tx.send("accepted.walk", t)
        msg = rx.receive(1.0)
        assert msg is not None and msg.outcome == "accepted.walk" and msg.t == t
        assert rx.receive(0.05) is None  # nothing more: returns, does not hang
    finally:
        tx.close()
        rx.close()
    assert not (tmp_path / "fb.sock").exists()


@pytest.mark.parametrize(("data", "kind"), [
    (b"", "empty"),
    (b"x" * 300, "oversize"),
    (b"\xff\xfe", "not_utf8"),
    (b"[1]", "not_object"),
    (b'{"v":1,"type":"outcome","outcome":"accepted.walk","seq":1,"t":1,"t":2}',
     "duplicate_key"),
    (b'{"v":2,"type":"outcome","outcome":"accepted.walk","seq":1,"t":1}', "bad_version"),
    (b'{"v":1,"type":"intent","outcome":"accepted.walk","seq":1,"t":1}', "bad_type"),
    (b'{"v":1,"type":"outcome","outcome":"accepted.fly","seq":1,"t":1}', "unknown_outcome"),
    (b'{"v":1,"type":"outcome","outcome":"accepted.walk","seq":1,"t":1,"x":0}',
     "unknown_field"),
    (b'{"v":1,"type":"outcome","outcome":"accepted.walk","seq":1}', "missing_field"),
    (b'{"v":1,"type":"outcome","outcome":"accepted.walk","seq":true,"t":1}',
     "bad_field_type"),
    (b'{"v":1,"type":"outcome","outcome":"accepted.walk","seq":1,"t":NaN}', "not_json"),
    (b'{"v":1,"type":"outcome","outcome":"accepted.walk","seq":1,"t":-1}', "out_of_range"),
])
def test_malformed_datagrams_are_refused_by_kind(data: bytes, kind: str) -> None:
    with pytest.raises(MessageRejected) as info:
        decode_outcome(data)
    assert info.value.kind == kind


def test_stale_future_and_replayed_are_not_played(tmp_path: Path,
                                                  caplog: pytest.LogCaptureFixture) -> None:
    rx = OutcomeReceiver(tmp_path / "fb.sock")
    try:
        now = 100.0
        ok = encode_outcome(OutcomeMessage("accepted.stop", 5, now - 0.01))
        with caplog.at_level(logging.WARNING):
            assert rx.accept(encode_outcome(OutcomeMessage("accepted.walk", 1, now - 3)),
                             now) is None
            assert rx.accept(encode_outcome(OutcomeMessage("accepted.walk", 2, now + 1)),
                             now) is None
            assert rx.accept(ok, now) is not None
            assert rx.accept(ok, now) is None  # the same datagram again
            # Same tick, later seq: two outcomes decided together are both played.
            assert rx.accept(encode_outcome(OutcomeMessage("safety.estop", 6, now - 0.01)),
                             now) is not None
        assert dict(rx.rejections.counts) == {"stale": 1, "future": 1, "replayed": 1}
        assert any("feedback socket: refused" in r.getMessage() for r in caplog.records)
    finally:
        rx.close()


def test_sender_without_a_listener_never_raises_and_logs_once(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    tx = OutcomeSender(tmp_path / "nobody.sock")
    with caplog.at_level(logging.WARNING):
        results = [tx.send("accepted.walk", time.monotonic()) for _ in range(50)]
    tx.close()
    assert results == [False] * 50 and tx.failed == 50
    lines = [r for r in caplog.records if "not delivered" in r.getMessage()]
    assert len(lines) == 1
