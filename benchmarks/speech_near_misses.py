"""Sentences that are not commands, said after the wake word: how many fire a command.

The main evaluation's distractors are non-commands *without* the wake word (the wake word
gate refuses them) or the wake word alone. This measures the case the gate cannot help
with: the wearer says "robot" and then something that is no command ("robot, what time is
it"). A grammar-constrained decoder maps any sound to the nearest command, so this is the
out-of-grammar rejection of the recogniser itself. Voices of both splits, clean audio.

    python benchmarks/speech_near_misses.py [--engine pocketsphinx]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
from pathlib import Path

from appliance.speech.capture import split_frames
from appliance.speech.evalset import (
    HELDOUT_VOICES,
    NEAR_MISSES,
    TUNE_VOICES,
    Voice,
    _place,
    _to_int16,
    synthesize,
)
from appliance.speech.pipeline import SpeechPipeline


def fired(pipeline: SpeechPipeline, voice: Voice, text: str, tmp: Path) -> list[str]:
    audio, _ = _place(synthesize(voice, text, tmp), 0.5, 0.6)
    pipeline.reset()
    return [e.intent for e in pipeline.process(split_frames(_to_int16(audio)))
            if e.intent is not None]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", default="pocketsphinx")
    args = ap.parse_args()
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpus[0]})
    print(f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cpus, "
          f"cpu {cpus[0]} used; python {platform.python_version()}")
    pipeline = SpeechPipeline.from_config(engine=args.engine)
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        for split, voices in (("tune", TUNE_VOICES), ("heldout", HELDOUT_VOICES)):
            n = bad = 0
            for voice in voices:
                for text in NEAR_MISSES:
                    intents = fired(pipeline, voice, text, tmp)
                    n += 1
                    if intents:
                        bad += 1
                        print(f"  {split} {voice.label}: {text!r} -> {intents}")
            print(f"{args.engine} {split}: {bad}/{n} near misses after the wake word fired a "
                  f"command ({100 * bad / n:.0f} %)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
