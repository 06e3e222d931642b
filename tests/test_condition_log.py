"""Retry loops log a lasting condition once, remind at a growing interval, and log its end:
the journal of a device that runs for months must not fill with one line per retry."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import pytest

from appliance.condition_log import ConditionLog, quiet_library_retries


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_an_hour_of_retries_every_second_is_a_handful_of_lines(
    caplog: pytest.LogCaptureFixture,
) -> None:
    clock = FakeClock()
    cond = ConditionLog(logging.getLogger("test.cond"), "CAN interface can0 not available",
                        clock=clock)
    with caplog.at_level(logging.INFO, logger="test.cond"):
        for second in range(3600):
            clock.now = float(second)
            cond.failing("[Errno 19] No such device")
        clock.now = 3600.0
        cond.cleared("interface open")
    lines = [r.getMessage() for r in caplog.records]
    # start, reminders after 60, 180, 420, 900, 1860 s (the interval doubles), end
    assert len(lines) == 7, lines
    assert lines[0].startswith("CAN interface can0 not available: [Errno 19]")
    assert "still, for 60 s" in lines[1] and "still, for 1860 s" in lines[5]
    assert lines[-1] == ("CAN interface can0 not available: over after 3600 s and 3600 "
                         "attempts (interface open)")
    assert not cond.active
    assert {r.levelno for r in caplog.records} == {logging.WARNING}  # the end shows too


def test_reminders_are_capped_and_a_new_outage_starts_afresh(
    caplog: pytest.LogCaptureFixture,
) -> None:
    clock = FakeClock()
    cond = ConditionLog(logging.getLogger("test.cap"), "mic", clock=clock,
                        first_reminder_s=60, max_reminder_s=600)
    with caplog.at_level(logging.INFO, logger="test.cap"):
        for second in range(0, 24 * 3600, 5):
            clock.now = float(second)
            cond.failing("gone")
        # a day: 1 start, reminders at 60, 180, 420, 900 s, then every 600 s: about 24 * 6
        # lines, never one per retry (17280 retries)
        assert 140 <= len(caplog.records) <= 150
        caplog.clear()
        cond.cleared()
        cond.cleared()  # once only
        clock.now += 1
        cond.failing("gone again")
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 2, messages
    assert messages[0].startswith("mic: over after 86395 s and 17280 attempts")
    assert messages[1].startswith("mic: gone again")


def test_python_can_s_per_attempt_error_is_dropped_and_others_kept(
    caplog: pytest.LogCaptureFixture,
) -> None:
    quiet_library_retries()
    quiet_library_retries()  # idempotent
    logger = logging.getLogger("can.interfaces.socketcan.socketcan")
    with caplog.at_level(logging.DEBUG, logger=logger.name):
        logger.error("Could not access SocketCAN device %s (%s)", "can0", "[Errno 19]")
        logger.error("some other socketcan error")
    assert [r.getMessage() for r in caplog.records] == ["some other socketcan error"]


def test_heartbeat_without_a_listener_logs_once(tmp_path: Path,
                                                caplog: pytest.LogCaptureFixture) -> None:
    from appliance.runtime.intent_socket import IntentServer
    from appliance.runtime.voice_process import Heartbeat

    path = tmp_path / "intent.sock"
    with caplog.at_level(logging.INFO, logger="appliance.runtime.voice_process"):
        beat = Heartbeat(path, period_s=0.005).start()
        deadline = time.monotonic() + 10
        while beat.failed < 40 and time.monotonic() < deadline:
            time.sleep(0.01)
        with IntentServer(path) as server:
            while beat.sent < 3 and time.monotonic() < deadline:
                server.receive()
                time.sleep(0.01)
        beat.stop()
    lines = [r.getMessage() for r in caplog.records if "heartbeat" in r.getMessage()]
    assert beat.failed >= 40 and beat.sent >= 3
    assert len(lines) == 2, lines
    assert "not delivered" in lines[0] and "over after" in lines[1]
