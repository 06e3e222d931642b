"""Runs one manifest row through a ``SpeechPipeline`` and scores what fired."""

from __future__ import annotations

from appliance.speech.capture import read_wav, split_frames
from appliance.speech.evaluation import ManifestRow, TrialResult
from appliance.speech.pipeline import SpeechPipeline


class FileEvaluator:
    def __init__(self, pipeline: SpeechPipeline) -> None:
        self.pipeline = pipeline

    def run(self, row: ManifestRow) -> TrialResult:
        samples = read_wav(row.wav)
        self.pipeline.reset()
        events = []
        scores = []
        for event in self.pipeline.process(split_frames(samples)):
            events.append(event)
            last = getattr(self.pipeline.recognizer, "last", None)
            if last is not None:  # the embedding engine's class and probability
                scores.append((last.label, last.probability))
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
