"""The voice process's side of feedback: outcomes in from the motion process, the voice
process's own outcomes (wake word alone, not understood, motion process unreachable), one
``PromptPlayer`` in front of the headset, and the player handed to the speech pipeline so it
knows when the appliance itself is sounding.

Whatever goes wrong here leaves recognition running: a prompt set that fails its checks, a
feedback socket that cannot be bound, a headset without an earpiece are each logged and the
voice process goes on without that part (the LEDs still show every decision).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from appliance.feedback.config import FeedbackConfig, load_feedback_config
from appliance.feedback.feedback_socket import OutcomeReceiver
from appliance.feedback.outcomes import NOT_UNDERSTOOD, WAKE
from appliance.feedback.player import PlayedPrompt, PromptPlayer
from appliance.feedback.prompt_bank import PromptError, load_prompt_bank
from appliance.runtime.intent_socket import SocketSetupError
from appliance.settings import ConfigError

log = logging.getLogger(__name__)

#: Pipeline reasons after which the wearer is asked to say it again: the wake word was heard
#: but no command was made of what followed.
SAY_AGAIN_REASONS = frozenset({"nlu_none", "low_confidence", "unexpected_words", "max_length"})


def local_outcome(event: Any) -> str | None:
    """The outcome the voice process tells about itself for one utterance event, if any.

    A command that was sent is answered by the motion process (accepted or refused, with the
    reason), so nothing is played here for it. The earcon marks the wake word when it was all
    the wearer said (the appliance is now listening for the command); after "robot, walk" in
    one breath the confirmation itself is the answer, and a tone before it would only delay it.
    """
    if event.intent is not None:
        return None
    if event.reason == "wake_word_only":
        return WAKE
    if event.wake_word and event.reason in SAY_AGAIN_REASONS:
        return NOT_UNDERSTOOD
    return None


@dataclass
class HeadsetFeedback:
    """Receiver thread + player; ``output`` is what pulls the player's samples (started and
    closed here)."""

    config: FeedbackConfig
    player: PromptPlayer
    receiver: OutcomeReceiver | None
    output: Any = None

    def __post_init__(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive_loop, name="feedback-receiver",
                                        daemon=True)

    def start(self) -> HeadsetFeedback:
        if self.output is not None:
            self.output.start()
        if self.receiver is not None:
            self._thread.start()
        return self

    def _receive_loop(self) -> None:
        assert self.receiver is not None
        while not self._stop.is_set():
            msg = self.receiver.receive(timeout_s=0.2)
            if msg is not None:
                self.player.play(msg.outcome, msg.t)

    def announce(self, outcome: str) -> PlayedPrompt | None:
        """An outcome the voice process decided itself."""
        return self.player.play(outcome, time.monotonic())

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        if self.receiver is not None:
            self.receiver.close()
        if self.output is not None:
            self.output.close()


def open_headset_feedback(config_path: str | Path | None, *, output: str = "device",
                          input_device: str = "", socket_path: Path | None = None,
                          socket_group: str = "") -> HeadsetFeedback | None:
    """Build the voice process's feedback from the config, or None (logged why) when it is
    off or its prompts cannot be used. ``output``: "device" (the headset through
    PortAudio) or "clocked" (no audio device: samples pulled in real time and kept)."""
    try:
        cfg, language = load_feedback_config(config_path)
    except ConfigError as exc:
        log.error("feedback: %s; running silent (LEDs only)", exc)
        return None
    if not cfg.enabled:
        log.info("feedback: off (feedback.enabled = false); LEDs only")
        return None
    try:
        bank = load_prompt_bank(language, cfg.prompts_dir, cfg.volume_db)
    except PromptError as exc:
        log.error("feedback: %s; running silent (LEDs only)", exc)
        return None
    player = PromptPlayer(bank, cfg.echo_tail_s)
    receiver = None
    path = socket_path or cfg.socket_path
    try:
        receiver = OutcomeReceiver(path, socket_group)
    except SocketSetupError as exc:
        log.error("feedback: %s; only the voice process's own prompts will play", exc)
    if output == "clocked":
        from appliance.feedback.headset_output import ClockedOutput

        sink: Any = ClockedOutput(player)
    else:
        from appliance.feedback.headset_output import SoundDeviceOutput

        sink = SoundDeviceOutput(player, cfg.output_device or input_device)
    log.info("feedback: %d prompts (%s) from %s, volume %+.0f dB, outcomes on %s",
             len(bank.sounds), language.name, bank.directory, cfg.volume_db, path)
    return HeadsetFeedback(cfg, player, receiver, sink)
