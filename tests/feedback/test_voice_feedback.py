"""The voice process's own outcomes: what it plays for an utterance without a command, for a
command it could not deliver, and once per outage of the motion process."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from appliance.feedback.config import FeedbackConfig
from appliance.feedback.player import PromptPlayer
from appliance.feedback.prompt_bank import load_prompt_bank
from appliance.feedback.prompt_list import load_prompt_list
from appliance.feedback.voice_feedback import HeadsetFeedback, local_outcome
from appliance.runtime.intent_socket import IntentSender, IntentServer
from appliance.runtime.voice_process import Heartbeat, SocketPublisher
from appliance.speech.events import Timings, UtteranceEvent


def event(text: str, intent: str | None, reason: str = "", wake: bool = True
          ) -> UtteranceEvent:
    return UtteranceEvent(text, intent, 0.9 if intent else 0.0, "pocketsphinx",
                          Timings(0.0, 1.0, 1.1, 5.0, 105.0), wake_word=wake, reason=reason)


@pytest.fixture
def feedback() -> HeadsetFeedback:
    bank = load_prompt_bank(load_prompt_list().language("en"))
    player = PromptPlayer(bank)
    player.output_available = True
    return HeadsetFeedback(FeedbackConfig(), player, None)


@pytest.mark.parametrize(("ev", "outcome"), [
    (event("robot", None, "wake_word_only"), "wake"),
    (event("robot what time is it", None, "unexpected_words"), "not_understood"),
    (event("robot sit", None, "low_confidence"), "not_understood"),
    (event("robot walk", "walk"), None),  # the motion process answers
    (event("hello there", None, "no_wake_word", wake=False), None),  # not for the appliance
    (event("walking", None, "own_prompt", wake=False), None),  # its own voice
])
def test_local_outcomes(ev: UtteranceEvent, outcome: str | None) -> None:
    assert local_outcome(ev) == outcome


def test_a_command_nobody_received_is_answered_by_the_voice_process(
        tmp_path: Path, feedback: HeadsetFeedback) -> None:
    sender = IntentSender(tmp_path / "nobody.sock", "voice")
    publisher = SocketPublisher(sender, feedback=feedback)
    publisher.publish(event("robot stop", "stop"))
    publisher.publish(event("robot", None, "wake_word_only"))
    sender.close()
    assert [p.outcome for p in feedback.player.history] == ["safety.motion_link_lost", "wake"]
    assert publisher.send_failures == 1


def test_heartbeat_outage_is_told_once(tmp_path: Path, feedback: HeadsetFeedback) -> None:
    path = tmp_path / "intent.sock"
    server = IntentServer(path)
    hb = Heartbeat(path, 0.05, feedback).start()
    try:
        time.sleep(0.2)
        server.close()  # the motion process goes away
        time.sleep(0.4)
    finally:
        hb.stop()
    assert hb.sent >= 2 and hb.failed >= 3
    assert [p.outcome for p in feedback.player.history] == ["safety.motion_link_lost"]
