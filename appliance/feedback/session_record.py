"""What a session would have played, for machines without a headset (the demo): the pulled
samples as one WAV (silence between prompts, so each prompt sits at its time) and the list of
prompts with their times and latencies as JSON next to it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from appliance.speech.capture import write_wav


def prompt_rows(player: Any) -> list[dict[str, Any]]:
    rows = []
    for p in list(player.history):
        start = None if p.device_sample is None else round(p.device_sample / player.rate_hz, 3)
        latency = (None if p.first_sample_s is None or p.decided_s is None
                   else round((p.first_sample_s - p.decided_s) * 1e3, 1))
        rows.append({"outcome": p.outcome, "phrase": player.bank.phrases.get(p.outcome, ""),
                     "start_s": start, "decision_to_first_sample_ms": latency,
                     "cut": p.cut, "dropped": p.dropped})
    return rows


def write_session_prompts(feedback: Any, wav_path: Path) -> list[dict[str, Any]]:
    """Write ``wav_path`` and ``wav_path.with_suffix('.json')``; returns the rows."""
    samples = feedback.output.samples() if hasattr(feedback.output, "samples") else None
    rows = prompt_rows(feedback.player)
    if samples is not None:
        write_wav(wav_path, samples, feedback.player.rate_hz)
    wav_path.with_suffix(".json").write_text(json.dumps(rows, indent=1) + "\n")
    return rows
