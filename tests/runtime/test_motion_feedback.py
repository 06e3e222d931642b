"""The motion process tells the voice process what it decided, over the real outcome socket:
after the tick's frame, never instead of it."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from appliance.feedback.feedback_socket import OutcomeReceiver
from tests.runtime.rig import Rig


@pytest.fixture
def rig_and_rx(tmp_path: Path) -> Iterator[tuple[Rig, OutcomeReceiver]]:
    rx = OutcomeReceiver(tmp_path / "feedback.sock")
    rig = Rig(tmp_path, feedback_socket_path=tmp_path / "feedback.sock")
    yield rig, rx
    rig.close()
    rx.close()


def outcomes(rx: OutcomeReceiver, n: int, timeout_s: float = 2.0) -> list[str]:
    got: list[str] = []
    deadline = time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < deadline:
        msg = rx.receive(0.05)
        if msg is not None:
            got.append(msg.outcome)
    return got


def test_accepted_refused_estop_and_reset_are_announced(
        rig_and_rx: tuple[Rig, OutcomeReceiver]) -> None:
    rig, rx = rig_and_rx
    rig.heartbeats()
    rig.say("sit")  # already sitting
    assert outcomes(rx, 1) == ["refused.already_sitting"]
    decided = rig.process.intents[-1].received_s
    rig.say("stand")
    got = outcomes(rx, 1)
    assert got == ["accepted.stand"]
    rig.wait_state("stand", 8.0)
    rig.say("speed_up")
    assert outcomes(rx, 1) == ["refused.not_walking"]
    # The e-stop (gpiozero's MockFactory pin, as in test_gpio_panel) and what follows it.
    pin = rig.pins.pin(rig.config.gpio.estop_pin)
    pin.drive_low()
    assert outcomes(rx, 1) == ["safety.estop"]
    rig.say("walk")
    assert outcomes(rx, 1) == ["refused.estop"]
    pin.drive_high()
    rig.process.reset_requested()
    assert outcomes(rx, 1) == ["reset.accepted"]
    assert decided > 0
    assert rig.process.stats.faults >= 1


def test_outcome_carries_the_decision_time_and_follows_the_frame(
        rig_and_rx: tuple[Rig, OutcomeReceiver]) -> None:
    rig, rx = rig_and_rx
    rig.heartbeats()
    rig.say("maintain")
    rx_msg = None
    deadline = time.monotonic() + 2.0
    while rx_msg is None and time.monotonic() < deadline:
        rx_msg = rx.receive(0.05)
    assert rx_msg is not None and rx_msg.outcome == "accepted.maintain"
    record = rig.process.intents[-1]
    assert rx_msg.t == record.received_s  # stamped with the decision, not the send


def test_no_voice_process_listening_costs_nothing(tmp_path: Path) -> None:
    rig = Rig(tmp_path, feedback_socket_path=tmp_path / "nobody.sock")
    try:
        rig.heartbeats()
        rig.say("stand")
        rig.wait_state("stand", 8.0)
        assert rig.process.intents[-1].accepted
        assert rig.process.feedback is not None and rig.process.feedback.failed >= 1
        assert rig.process.stats.faults == 0
    finally:
        rig.close()
