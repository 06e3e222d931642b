"""Runs one manifest row through a ``SpeechPipeline`` and scores what fired.

With ``prompts`` (``eval-speech --prompts-leak-db``), the appliance's spoken feedback is
played where it would have been (after each decision) and leaks into the microphone signal
through a simulated headset path (appliance.feedback.echo_path); every file is then followed
by ``pad_s`` of its own background, so a prompt started near its end is heard in full.
``pad_s`` without ``prompts`` gives the baseline on the same audio.

Every trial records class scores for the DET plot (``eval-speech --plot``): the embedding
engine's class and probability per utterance, or, for the engines that have no class scores,
each fired event's intent and confidence.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from appliance.speech.capture import read_wav, split_frames
from appliance.speech.evaluation.scoring import ManifestRow, TrialResult
from appliance.speech.pipeline import SpeechPipeline


class FileEvaluator:
    def __init__(self, pipeline: SpeechPipeline, *, prompts: Any = None,
                 leak_db: float = -20.0, pad_s: float = 0.0) -> None:
        self.pipeline = pipeline
        self.prompts = prompts  # a PromptBank, or None: no feedback
        self.leak_db = leak_db
        self.pad_s = pad_s
        self.played: list[str] = []  # outcomes played, over all files

    @property
    def scores_classes(self) -> bool:
        """The engine scores every utterance's class (embedding, fusion: ``last``); the
        others are scored by what fired."""
        return hasattr(self.pipeline.recognizer, "last")

    def run(self, row: ManifestRow) -> TrialResult:
        samples = read_wav(row.wav)
        self.pipeline.reset()
        events = []
        scores = []
        frames: Any
        player = None
        if self.pad_s > 0:
            from appliance.feedback.echo_path import background_pad

            samples = np.concatenate((samples, background_pad(samples, self.pad_s)))
        frames = split_frames(samples)
        if self.prompts is not None:
            from appliance.feedback.echo_path import EchoPath
            from appliance.feedback.player import PromptPlayer

            player = PromptPlayer(self.prompts)
            frames = EchoPath(player, self.leak_db).mix(frames)
        self.pipeline.own_sound = player
        for event in self.pipeline.process(frames):
            events.append(event)
            if player is not None:
                from appliance.feedback.echo_path import simulated_outcome

                outcome = simulated_outcome(event)
                if outcome is not None:
                    player.play(outcome)
                    self.played.append(outcome)
            last = getattr(self.pipeline.recognizer, "last", None)
            if last is not None:  # the embedding engine's class and probability
                scores.append((last.label, last.probability))
            elif event.intent is not None:
                # Engines without class scores (whisper, pocketsphinx, vosk): what fired, at
                # the event's confidence. A DET over these covers thresholds above the
                # engine's own floors only: what the engine refused has no score here.
                scores.append((f"wake:{event.intent}", event.confidence))
        if not scores and not self.scores_classes:
            scores.append(("none", 0.0))  # scored, and nothing fired: counts at every threshold
        stats = self.pipeline.stats()
        fired = [e.intent for e in events if e.intent is not None]
        latency = None
        for e in events:
            if e.intent is not None:
                t = e.timings
                latency = (((t.decided_at_s - row.speech_end_s) * 1000.0 + t.finalize_ms)
                           if row.speech_end_s is not None else t.latency_ms)
                break
        hypothesis = " ".join(e.text for e in events if e.text)
        return TrialResult(row, fired, hypothesis, latency, stats.processing_s, stats.audio_s,
                           tuple(scores))
