"""Commands said with pauses: "robot ... stand up" and "robot, stand ... up".

Many wearers (after a stroke, with multiple sclerosis) speak slowly and stop between words;
a synthetic voice never does, so the eval set cannot say whether the endpointer's hangovers
and the wake word's armed window serve them. Here every voice of a split says the wake word
and a command as separate recordings, joined by silence: a pause after the wake word, or a
pause inside a command of two words. Each is said clean and in fan noise at 10 dB (the noise
runs through the pauses). Counted: commands not heard as their intent, and commands heard as
another one (a pause must never turn a command into a different motion).

    python benchmarks/speech_paused_commands.py [--engine whisper] [--split tune|heldout|both]
                                                [--config FILE]

The short pause (0.3 s) is under the long hangover (0.5 s): one utterance. The longer ones
end the utterance at the pause: "robot" alone arms the gate for ``wake_window_s`` (3 s) and
the command after it is taken in that window; a command cut inside ("robot, speed" + "up")
is heard when its first word is a command of its own ("robot, stand"), and with the Whisper
engine when the rest comes in the window its first words armed (the engine joins them).
"""

from __future__ import annotations

import argparse
import collections
import tempfile
from pathlib import Path

import numpy as np
from speech_near_misses import (
    add_common_arguments,
    fired_by_speech,
    pipeline_on_one_core,
    selected_splits,
)

from appliance.speech.capture import SAMPLE_RATE_HZ
from appliance.speech.evaluation.evalset import active_power, synthesize
from appliance.speech.tts import Voice

#: The first phrase of each intent in the paper's list: what a wearer is taught to say.
COMMANDS = (("keep moving", "maintain"), ("stand up", "stand"), ("sit down", "sit"),
            ("stop", "stop"), ("walk forward", "walk"), ("slow down", "slow_down"),
            ("speed up", "speed_up"))
#: Two-word commands, split at their first word for the pause inside.
SPLIT_COMMANDS = (("keep moving", "maintain"), ("stand up", "stand"), ("sit down", "sit"),
                  ("stop moving", "stop"), ("walk forward", "walk"), ("slow down", "slow_down"),
                  ("speed up", "speed_up"))
PAUSES_AFTER_WAKE_S = (0.3, 0.7, 1.2)
PAUSES_INSIDE_S = (0.3, 0.7)


def trimmed(x: np.ndarray) -> np.ndarray:
    """A recording without the synthesizer's silence around it (above 1 % of its peak)."""
    loud = np.flatnonzero(np.abs(x) > 0.01 * np.abs(x).max())
    return x[loud[0] : loud[-1] + 1] if loud.size else x


def paused(parts: list[np.ndarray], pause_s: float) -> np.ndarray:
    """The parts at one level (the voice's own), joined by ``pause_s`` of silence."""
    gap = np.zeros(int(pause_s * SAMPLE_RATE_HZ))
    out: list[np.ndarray] = []
    for k, part in enumerate(parts):
        if k:
            out.append(gap)
        out.append(part / (np.sqrt(active_power(part)) + 1e-12))
    return np.concatenate(out)


def cases(voice: Voice, tmp: Path) -> list[tuple[str, str, list[np.ndarray], float]]:
    """(condition, what is said, its parts, the pause): every pause of both kinds."""
    wake = trimmed(synthesize(voice, "robot", tmp))
    out = []
    for text, intent in COMMANDS:
        command = trimmed(synthesize(voice, text, tmp))
        for p in PAUSES_AFTER_WAKE_S:
            out.append((f"after wake {p:.1f} s", intent, [wake, command], p))
    for text, intent in SPLIT_COMMANDS:
        first, rest = text.split(" ", 1)
        head = trimmed(synthesize(voice, f"robot, {first}", tmp))
        tail = trimmed(synthesize(voice, rest, tmp))
        for p in PAUSES_INSIDE_S:
            out.append((f"inside {p:.1f} s", intent, [head, tail], p))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common_arguments(ap, "whisper")
    args = ap.parse_args()
    pipeline = pipeline_on_one_core(args)
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        for split, voices in selected_splits(args):
            rng = np.random.default_rng(29)
            missed: collections.Counter[str] = collections.Counter()
            said: collections.Counter[str] = collections.Counter()
            wrong = 0
            for voice in voices:
                for condition, intent, parts, pause_s in cases(voice, tmp):
                    speech = paused(parts, pause_s)
                    for noise in (None, ("fan", 10.0, rng)):
                        got = fired_by_speech(pipeline, speech, tmp, noise, tail_s=0.8)
                        where = "clean" if noise is None else "fan 10 dB"
                        for key in (f"{condition}, {where}", where, "all"):
                            said[key] += 1
                            missed[key] += got != [intent]
                        if got and got != [intent]:
                            wrong += 1
                            print(f"  {split} {voice.label} {condition} {where}: {intent} -> "
                                  f"{got}", flush=True)
            print(f"{args.engine} {split}: {said['all']} commands, IER clean "
                  f"{100 * missed['clean'] / said['clean']:.1f} %, fan 10 dB "
                  f"{100 * missed['fan 10 dB'] / said['fan 10 dB']:.1f} %, all "
                  f"{100 * missed['all'] / said['all']:.1f} %; {wrong} fired another command")
            for key in sorted(said):
                if "," in key:
                    print(f"  {key:26s} {100 * missed[key] / said[key]:5.1f} % of {said[key]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
