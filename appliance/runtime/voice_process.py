"""The voice process: the speech pipeline's intents, published on the intent socket, plus a
heartbeat so the motion process knows the wearer can still say "stop".

The heartbeat runs in its own thread, independent of recognition: a long utterance or a slow
decode must not look like a dead voice process. If the motion process is not there yet (or
restarting), sends fail quietly and are counted; the voice process keeps listening.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from appliance.condition_log import ConditionLog
from appliance.feedback.outcomes import MOTION_LINK_LOST
from appliance.feedback.voice_feedback import HeadsetFeedback, local_outcome
from appliance.runtime.intent_protocol import KNOWN_INTENTS
from appliance.runtime.intent_socket import IntentSender

log = logging.getLogger(__name__)

SOURCE = "voice"


@dataclass
class HeardCommand:
    """One utterance and what became of it on the socket (the demo prints these)."""

    text: str
    intent: str | None
    confidence: float
    reason: str
    sent: bool
    audio: str = ""


@dataclass
class SocketPublisher:
    """A speech ``Publisher`` that sends each utterance's intent as an intent message."""

    sender: IntentSender
    heard: list[HeardCommand] = field(default_factory=list)
    send_failures: int = 0
    audio_name: str = ""
    feedback: HeadsetFeedback | None = None

    def publish(self, event: Any) -> None:
        intent = event.intent
        sent = False
        if intent is not None and intent in KNOWN_INTENTS:
            try:
                self.sender.send_intent(intent, float(event.confidence))
                sent = True
            except OSError as exc:
                self.send_failures += 1
                log.warning("voice: could not send %s: %s", intent, exc)
        elif intent is not None:
            log.warning("voice: pipeline gave an intent the motion process does not know: %r",
                        intent)
        log.info("voice: heard %r -> %s%s", event.text, intent or f"no command ({event.reason})",
                 "" if sent or intent is None else " (not sent)")
        self.heard.append(HeardCommand(event.text, intent, float(event.confidence),
                                       event.reason, sent, self.audio_name))
        if self.feedback is not None:
            outcome = local_outcome(event)
            if intent is not None and not sent:
                outcome = MOTION_LINK_LOST  # heard, but nobody could act on it
            if outcome is not None:
                self.feedback.announce(outcome)


class Heartbeat:
    """Sends a heartbeat every ``period_s`` from a thread until stopped."""

    def __init__(self, socket_path: Path, period_s: float,
                 feedback: HeadsetFeedback | None = None) -> None:
        self.sender = IntentSender(socket_path, SOURCE)
        self.period_s = period_s
        self.feedback = feedback
        self.sent = 0
        self.failed = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="voice-heartbeat", daemon=True)

    def start(self) -> Heartbeat:
        self._thread.start()
        return self

    def _run(self) -> None:
        down = ConditionLog(log, f"heartbeat to {self.sender.path} not delivered (motion "
                            "process not listening, or not reading)")
        while True:
            try:
                self.sender.send_control("heartbeat")
                self.sent += 1
                down.cleared("the motion process listens again")
            except OSError as exc:
                self.failed += 1  # motion process not (yet) listening: keep trying
                if not down.active and self.sent and self.feedback is not None:
                    # It was listening and went away: tell the wearer once per outage.
                    self.feedback.announce(MOTION_LINK_LOST)
                down.failing(exc)
            if self._stop.wait(self.period_s):
                return

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.sender.close()


class VoiceProcess:
    """Speech pipeline + socket publisher + heartbeat, and optionally the headset feedback
    (whose player the pipeline then consults, so it never acts on the appliance's own voice).
    """

    def __init__(self, pipeline: Any, socket_path: Path, heartbeat_period_s: float,
                 feedback: HeadsetFeedback | None = None) -> None:
        self.pipeline = pipeline
        self.feedback = feedback
        if feedback is not None:
            pipeline.own_sound = feedback.player
        self.sender = IntentSender(socket_path, SOURCE)
        self.publisher = SocketPublisher(self.sender, feedback=feedback)
        self.heartbeat = Heartbeat(socket_path, heartbeat_period_s, feedback)

    def start(self) -> VoiceProcess:
        if self.feedback is not None:
            self.feedback.start()
        self.heartbeat.start()
        return self

    def hear_file(self, path: Path) -> list[HeardCommand]:
        """Run one WAV file through the pipeline; returns what it heard."""
        from appliance.speech.capture import WavFileSource

        n = len(self.publisher.heard)
        self.publisher.audio_name = Path(path).name
        self.pipeline.reset()
        self.pipeline.run(WavFileSource(path), self.publisher)
        return self.publisher.heard[n:]

    def hear_files(self, paths: Iterable[Path]) -> list[HeardCommand]:
        out: list[HeardCommand] = []
        for p in paths:
            out += self.hear_file(p)
        return out

    def listen(self, source: Any) -> None:
        """Run the pipeline on a live source until it ends."""
        self.pipeline.run(source, self.publisher)

    def close(self) -> None:
        self.heartbeat.stop()
        self.sender.close()
        if self.feedback is not None:
            self.feedback.close()
