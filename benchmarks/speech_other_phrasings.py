"""Commands in other words than the eval set's: how many are heard as what they mean.

The eval set says the paper's phrases and a few variants of them, and every engine's choices
were made on those. A wearer says what comes naturally, and the intents file has about a
hundred phrases: this says 21 of the others (``OTHER_PHRASINGS``, three per intent, none said
by the eval set or the voice bank) in every voice of a split, clean and in fan noise at
10 dB, and counts the commands not heard as their intent and the wrong commands among them.

    python benchmarks/speech_other_phrasings.py [--engine whisper] [--split tune|heldout|both]
                                                [--config FILE]
"""

from __future__ import annotations

import argparse
import collections
import tempfile
from pathlib import Path

import numpy as np
from speech_near_misses import (
    add_common_arguments,
    fired,
    pipeline_on_one_core,
    selected_splits,
)

from appliance.speech.evaluation.evalset import OTHER_PHRASINGS


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common_arguments(ap, "whisper")
    args = ap.parse_args()
    pipeline = pipeline_on_one_core(args)
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        for split, voices in selected_splits(args):
            rng = np.random.default_rng(23)
            missed: collections.Counter[str] = collections.Counter()
            said: collections.Counter[str] = collections.Counter()
            wrong = 0
            for voice in voices:
                for text, intent in OTHER_PHRASINGS:
                    for noise in (None, ("fan", 10.0, rng)):
                        got = fired(pipeline, voice, text, tmp, noise)
                        where = "clean" if noise is None else "fan_10dB"
                        for key in (where, intent, "all"):
                            said[key] += 1
                            missed[key] += got != [intent]
                        if got and got != [intent]:
                            wrong += 1
                            print(f"  {split} {voice.label} {where}: {text!r} -> {got}")
            per = ", ".join(f"{k} {100 * missed[k] / said[k]:.1f} %" for k in sorted(said)
                            if k not in ("all", "clean", "fan_10dB"))
            print(f"{args.engine} {split}: IER clean {100 * missed['clean'] / said['clean']:.1f}"
                  f" %, fan 10 dB {100 * missed['fan_10dB'] / said['fan_10dB']:.1f} %, all "
                  f"{100 * missed['all'] / said['all']:.1f} % of {said['all']}; {wrong} fired "
                  f"another command; per intent: {per}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
