"""Sentences that are not commands, said after the wake word: how many fire a command.

The main evaluation's distractors are non-commands *without* the wake word (the wake word
gate refuses them) or the wake word alone. This measures the case the gate cannot help
with: the wearer says "robot" and then something that is no command ("robot, what time is
it"). A grammar-constrained decoder maps any sound to the nearest command, so this is the
out-of-grammar rejection of the recogniser itself. Voices of both splits, clean audio.

    python benchmarks/speech_near_misses.py [--engine pocketsphinx] [--more]
                                            [--split tune|heldout|both] [--config FILE]

``--more``: the 30 sentences of ``MORE_NEAR_MISSES`` instead, each clean and once in noise
(fan 10 dB, fan 5 dB, babble 10 dB in turn), where a gap between words in noise can end the
utterance at the command the sentence starts with. A stop is counted apart: a stop word after
the wake word is read as stop on purpose ("robot, stop the music"), and ends in a hold.

``--no-wake``: the 20 commands of ``COMMANDS_WITHOUT_WAKE``, said without the wake word behind
one or two other words ("we'll go forward", "Robert, sit down"), clean and once in noise as
with ``--more``. Every intent fired counts, a stop too: without the wake word nothing may
fire. Those behind a word that sounds like the wake word are counted apart.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from appliance.speech.capture import split_frames
from appliance.speech.evaluation.evalset import (
    COMMANDS_WITHOUT_WAKE,
    HELDOUT_VOICES,
    MORE_NEAR_MISSES,
    NEAR_MISSES,
    TUNE_VOICES,
    Voice,
    _mix,
    _place,
    active_power,
    make_noise,
    synthesize,
    to_int16_at_peak,
)
from appliance.speech.pipeline import SpeechPipeline

NOISES = (("fan", 10.0), ("fan", 5.0), ("babble", 10.0))
#: The leads of ``COMMANDS_WITHOUT_WAKE`` that sound like the wake word, counted apart.
SOUND_ALIKES = ("nobody", "robert", "robin", "rob", "bobby", "roberta")


def fired(pipeline: SpeechPipeline, voice: Voice, text: str, tmp: Path,
          noise: tuple[str, float, np.random.Generator] | None = None) -> list[str]:
    return fired_by_speech(pipeline, synthesize(voice, text, tmp), tmp, noise)


def fired_by_speech(pipeline: SpeechPipeline, speech: np.ndarray, tmp: Path,
                    noise: tuple[str, float, np.random.Generator] | None = None,
                    tail_s: float = 0.6) -> list[str]:
    """The intents ``speech`` fires, placed after 0.5 s of silence and before ``tail_s``,
    with ``noise`` (kind, SNR, generator) over all of it."""
    audio, _ = _place(speech, 0.5, tail_s)
    if noise is not None:
        kind, snr_db, rng = noise
        audio = _mix(audio, make_noise(kind, len(audio), rng, tmp), snr_db,
                     active_power(speech))
    pipeline.reset()
    return [e.intent for e in pipeline.process(split_frames(to_int16_at_peak(audio)))
            if e.intent is not None]


def add_common_arguments(ap: argparse.ArgumentParser, engine: str) -> None:
    ap.add_argument("--engine", default=engine)
    ap.add_argument("--config", type=Path, default=None, help="config file (default: shipped)")
    ap.add_argument("--split", choices=("tune", "heldout", "both"), default="both")
    ap.add_argument("--cpu", type=int, default=None,
                    help="the CPU to pin to (default: the first this process may use); two "
                         "runs at once each on their own")


def pipeline_on_one_core(args: argparse.Namespace) -> SpeechPipeline:
    """The pipeline of ``--engine`` / ``--config``, this process pinned to one CPU (the
    targets are for one core), the machine printed."""
    cpus = sorted(os.sched_getaffinity(0))
    cpu = cpus[0] if args.cpu is None else args.cpu
    if cpu not in cpus:
        raise SystemExit(f"--cpu {cpu}: not one of the CPUs this process may use {cpus}")
    os.sched_setaffinity(0, {cpu})
    print(f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cpus, "
          f"cpu {cpu} used; python {platform.python_version()}")
    return SpeechPipeline.from_config(args.config, engine=args.engine)


def selected_splits(args: argparse.Namespace) -> Iterator[tuple[str, tuple[Voice, ...]]]:
    for split, voices in (("tune", TUNE_VOICES), ("heldout", HELDOUT_VOICES)):
        if args.split in ("both", split):
            yield split, voices


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common_arguments(ap, "pocketsphinx")
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--more", action="store_true", help="MORE_NEAR_MISSES, clean and in noise")
    which.add_argument("--no-wake", action="store_true",
                       help="COMMANDS_WITHOUT_WAKE, clean and in noise")
    args = ap.parse_args()
    sentences = MORE_NEAR_MISSES if args.more else COMMANDS_WITHOUT_WAKE if args.no_wake \
        else NEAR_MISSES
    in_noise = args.more or args.no_wake
    pipeline = pipeline_on_one_core(args)
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        for split, voices in selected_splits(args):
            rng = np.random.default_rng(11)
            n = bad = stops = alikes = alikes_moving = 0
            for voice in voices:
                for j, text in enumerate(sentences):
                    kind, snr = NOISES[j % len(NOISES)]
                    for noise in ([None, (kind, snr, rng)] if in_noise else [None]):
                        intents = fired(pipeline, voice, text, tmp, noise)
                        n += 1
                        where = "clean" if noise is None else f"{kind} {snr:g} dB"
                        if intents and set(intents) == {"stop"} and args.more:
                            stops += 1
                        elif intents and args.no_wake and text.split(",")[0].split()[0].lower() \
                                in SOUND_ALIKES:
                            alikes += 1
                            alikes_moving += set(intents) != {"stop"}
                            print(f"  {split} {voice.label} {where}: {text!r} -> {intents} "
                                  "(a sound-alike)")
                        elif intents:
                            bad += 1
                            print(f"  {split} {voice.label} {where}: {text!r} -> {intents}")
            also = f"; {stops} more fired only stop" if args.more else \
                f"; {alikes} more behind a sound-alike of the wake word ({alikes_moving} of " \
                "them more than a stop)" if args.no_wake else ""
            what = "commands without the wake word" if args.no_wake else \
                "near misses after the wake word"
            print(f"{args.engine} {split}: {bad}/{n} {what} fired a command "
                  f"({100 * bad / n:.1f} %){also}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
