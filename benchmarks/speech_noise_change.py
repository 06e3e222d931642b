"""The paper's open problem: a command spoken soon after the wearer walks from a quiet room
into fan noise. Measures the intent error rate by delay after the noise step, for:

- ``continuous``: RNNoise runs on, adapting by itself (the paper's setup),
- ``reset``: the pipeline restarts RNNoise when the background level jumps (default),
- ``raw``: no denoising of the recogniser's input (RNNoise only for endpointing),
- ``steady``: the same noise present from the start (what the change itself costs).

    python benchmarks/speech_noise_change.py [--split tune|heldout|all] [--snr-db 5]
        [--noises fan,hum]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from appliance.speech.capture import SAMPLE_RATE_HZ, split_frames
from appliance.speech.evaluation.evalset import (
    HELDOUT_NOISES,
    HELDOUT_VOICES,
    PAPER_PHRASES,
    PHRASE_INTENT,
    TUNE_NOISES,
    TUNE_VOICES,
    _mix,
    active_power,
    make_noise,
    synthesize,
    to_int16_at_peak,
)
from appliance.speech.pipeline import SpeechPipeline

DELAYS_S = (0.2, 0.5, 1.0, 2.0)
QUIET_S = 2.5


def build_cases(voices, noises, snr_db: float, seed: int = 3):
    rng = np.random.default_rng(seed)
    cases = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for voice in voices:
            for k, phrase in enumerate(PAPER_PHRASES[::2]):
                speech = synthesize(voice, f"robot {phrase}", tmp)
                power = active_power(speech)
                for delay in DELAYS_S:
                    lead = int((QUIET_S + delay) * SAMPLE_RATE_HZ)
                    clean = np.concatenate([np.zeros(lead), speech,
                                            np.zeros(int(0.7 * SAMPLE_RATE_HZ))])
                    noise = make_noise(noises[k % len(noises)], len(clean), rng, tmp)
                    step = noise.copy()
                    step[: int(QUIET_S * SAMPLE_RATE_HZ)] *= 0.01  # quiet room: -40 dB
                    change = to_int16_at_peak(_mix(clean, step, snr_db, power))
                    steady = to_int16_at_peak(_mix(clean, noise, snr_db, power))
                    cases.append((delay, PHRASE_INTENT[phrase], change, steady))
    return cases


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=("tune", "heldout", "all"), default="all")
    ap.add_argument("--snr-db", type=float, default=5.0)
    ap.add_argument("--noises", default="fan,hum",
                    help="stationary noises, as in the paper's fume hood (default fan,hum)")
    args = ap.parse_args()
    voices = {"tune": TUNE_VOICES, "heldout": HELDOUT_VOICES,
              "all": TUNE_VOICES + HELDOUT_VOICES}[args.split]
    noises = tuple(args.noises.split(","))
    known = TUNE_NOISES + HELDOUT_NOISES
    if not set(noises) <= set(known):
        ap.error(f"--noises: choose from {', '.join(known)}")
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpus[-1]})  # one core
    t0 = time.perf_counter()
    cases = build_cases(voices, noises, args.snr_db)
    base = SpeechPipeline.from_config()
    cfg = base.config

    def variant(enabled: bool, reset: bool) -> SpeechPipeline:
        dn = dataclasses.replace(cfg.denoise, enabled=enabled, reset_on_noise_change=reset)
        return SpeechPipeline(cfg.replace(denoise=dn), base.recognizer, base.vocab,
                              base.intent_parser)

    strategies = {
        "continuous": (variant(True, False), 2),
        "reset": (variant(True, True), 2),
        "raw": (variant(False, False), 2),
        "steady": (variant(True, False), 3),
    }
    print(f"noise step quiet -> noise at {args.snr_db:g} dB SNR, {len(cases)} commands per "
          f"strategy ({len(voices)} voices, noises {', '.join(noises)}; split {args.split})")
    print(f"{'strategy':12s} " + " ".join(f"{'IER@' + format(d, 'g') + 's':>9s}"
                                          for d in DELAYS_S) + f" {'IER all':>9s} {'resets':>7s}")
    for name, (pipeline, column) in strategies.items():
        errors = {d: 0 for d in DELAYS_S}
        totals = {d: 0 for d in DELAYS_S}
        resets = 0
        for case in cases:
            delay, intent, audio = case[0], case[1], case[column]
            pipeline.reset()
            fired = [e.intent for e in pipeline.process(split_frames(audio)) if e.intent]
            resets += pipeline.stats().denoiser_resets
            totals[delay] += 1
            errors[delay] += int(fired != [intent])
        row = " ".join(f"{100 * errors[d] / totals[d]:8.1f}%" for d in DELAYS_S)
        overall = 100 * sum(errors.values()) / sum(totals.values())
        print(f"{name:12s} {row} {overall:8.1f}% {resets:7d}")
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
