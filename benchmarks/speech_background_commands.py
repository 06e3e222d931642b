"""Commands said by other people in a noisy room: does the appliance act on them?

In a rehabilitation gym the wearer is not the only one talking, and what the others say
("stand up", "let's walk", "you can sit down now") are the wearer's own commands without the
wake word. Here minutes of babble run through the pipeline with such commands in them, said
by the split's voices every 2-6 s at the wearer's level or 6 dB under it, and with no wearer
speech at all. Every command that fires is a false activation; the utterances that arm the
gate (the wake word alone) are counted too, because in an armed window the next utterance
is taken as a command without the wake word.

    python benchmarks/speech_background_commands.py [--engine whisper] [--split tune|heldout|both]
                                                    [--config FILE] [--minutes 3]

Levels are relative to a nominal wearer level (the active level of the split's first voice
saying "robot, stand up"): babble at 10 or 5 dB under it, as in the eval set's conditions.
The babble is six talkers of the split's voices saying the eval set's babble sentences in a
random order, as long as the run (never a loop).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from speech_near_misses import add_common_arguments, pipeline_on_one_core, selected_splits

from appliance.speech.capture import SAMPLE_RATE_HZ, split_frames
from appliance.speech.evaluation.evalset import BABBLE_SENTENCES, active_power, synthesize
from appliance.speech.pipeline import SpeechPipeline
from appliance.speech.tts import Voice

#: What others in the room say: the wearer's commands, and sentences around them, no wake word.
OTHERS_SAY = ("stand up", "walk forward", "sit down", "stop", "keep moving", "slow down",
              "speed up", "let's walk", "stand up please", "you can sit down now")
#: (babble under the wearer's level, others' commands against it in dB; None: no one talks)
CONDITIONS = ((10.0, None), (10.0, -6.0), (10.0, 0.0), (5.0, -6.0))
TALKERS = 6


def babble(clips: list[np.ndarray], n: int, rng: np.random.Generator) -> np.ndarray:
    """Six talkers, each saying ``clips`` (unit power) in a random order with short gaps,
    unit power. Not the eval set's babble: that is a 12 s loop, and a firing in it would
    come back every 12 s."""
    x = np.zeros(n)
    for talker in range(TALKERS):
        t = int(rng.integers(0, SAMPLE_RATE_HZ))
        gain = 0.6 + 0.4 * (talker % 2)
        while t < n:
            c = clips[int(rng.integers(len(clips)))]
            x[t : t + len(c)] += gain * c[: n - t]
            t += len(c) + int(rng.uniform(0.1, 0.6) * SAMPLE_RATE_HZ)
    return x / np.sqrt(np.mean(x**2))


def room(voices: tuple[Voice, ...], wearer: np.ndarray, clips: list[np.ndarray],
         babble_db: float, talk_db: float | None, minutes: float, rng: np.random.Generator,
         tmp: Path) -> tuple[np.ndarray, int]:
    """The room's sound at the headset as 16-bit samples (at the eval set's scale: the
    nominal ``wearer``'s loudest at half of full scale) and how many commands others said
    in it."""
    level = active_power(wearer)
    n = int(minutes * 60 * SAMPLE_RATE_HZ)
    x = babble(clips, n, rng) * np.sqrt(level / 10 ** (babble_db / 10))
    said = 0
    t = int(1.5 * SAMPLE_RATE_HZ)
    while talk_db is not None and t < n - 3 * SAMPLE_RATE_HZ:
        voice = voices[int(rng.integers(len(voices)))]
        s = synthesize(voice, OTHERS_SAY[said % len(OTHERS_SAY)], tmp)
        s = s * np.sqrt(level / active_power(s)) * 10 ** (talk_db / 20)
        x[t : t + len(s)] += s[: n - t]
        said += 1
        t += len(s) + int(rng.uniform(2.0, 6.0) * SAMPLE_RATE_HZ)
    scale = 0.5 * 32767 / np.abs(wearer).max()
    return np.clip(np.round(x * scale), -32768, 32767).astype(np.int16), said


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common_arguments(ap, "whisper")
    ap.add_argument("--minutes", type=float, default=3.0, help="per condition")
    args = ap.parse_args()
    pipeline: SpeechPipeline = pipeline_on_one_core(args)
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        for split, voices in selected_splits(args):
            rng = np.random.default_rng(8)
            wearer = synthesize(voices[0], "robot, stand up", tmp)
            clips = [c / np.sqrt(active_power(c)) for c in
                     (synthesize(v, t, tmp) for v in voices for t in BABBLE_SENTENCES)]
            fired_total = 0
            for babble_db, talk_db in CONDITIONS:
                pcm, said = room(voices, wearer, clips, babble_db, talk_db, args.minutes, rng,
                                 tmp)
                pipeline.reset()
                events = list(pipeline.process(split_frames(pcm)))
                fired = [(e.intent, e.text) for e in events if e.intent is not None]
                armed = sum(e.reason == "wake_word_only" for e in events)
                fired_total += len(fired)
                who = "no one else" if talk_db is None else f"{said} commands at {talk_db:+.0f} dB"
                print(f"{args.engine} {split}: babble {babble_db:.0f} dB under the wearer, "
                      f"{who}, {args.minutes:g} min: {len(events)} utterances, {armed} armed "
                      f"the gate, fired {len(fired)} {fired}", flush=True)
            hours = len(CONDITIONS) * args.minutes / 60.0
            print(f"{args.engine} {split}: {fired_total} commands fired in "
                  f"{len(CONDITIONS) * args.minutes:g} min ({fired_total / hours:.0f} per hour)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
