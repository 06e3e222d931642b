"""Commands said while the exoskeleton walks, over the sound of its own motors.

The commands a wearer gives while walking (stop, slow down, speed up, keep moving) are said
over six geared motors whining with every step, and the eval set has no such noise: its fan
and hum are steady and its babble is speech. This takes a split's clean commands of those
four intents and its distractors (with and without the wake word), puts 2.5 s of walking
before each (the gate's noise floor has learnt the motors by then, as it would have after a
few steps) and mixes in the model of ``appliance.speech.evaluation.walking_noise``, driven
by the gait the motion process plays: at 20, 10 and 5 dB SNR at the shipped pace, and at 10 dB two
"speed up"s faster. It also plays the motors alone (8 s, six starts, both paces), which must
fire nothing.

It prints per variant the intent error rate, the stops missed, the false activations and
the latency, all from one run on one core, and lists every command that fired wrongly.
Nothing is chosen on it. The motor sound is a model with assumed numbers (no H3 recording is
available here): read it as a bound for a whining, stepping noise.

    python benchmarks/speech_while_walking.py [--engine whisper] [--split tune|heldout|both]
        [--cpu N] [--evalset out/speech_evalset] [--variants NAME ...] [--config FILE]
        [--verbose]

The eval set must exist (``make speech-evalset``).
"""

from __future__ import annotations

import argparse
import logging
import tempfile
from pathlib import Path

import numpy as np
from speech_near_misses import pipeline_on_one_core
from speech_recording_conditions import VariantTally, evalset_arguments, split_manifests

from appliance.speech.capture import SAMPLE_RATE_HZ, read_wav, write_wav
from appliance.speech.evaluation.evalset import active_power
from appliance.speech.evaluation.runner import FileEvaluator
from appliance.speech.evaluation.scoring import ManifestRow, read_manifest
from appliance.speech.evaluation.walking_noise import Gait, steady_gait, walking_noise

WALKING_INTENTS = ("stop", "slow_down", "speed_up", "maintain")
LEAD_S = 2.5  # walking before the file's own 0.5 s of lead-in
MOTORS_ALONE_S = 8.0
PEAK = 0.5  # the eval set's -6 dBFS peaks
#: name -> (SNR in dB, "speed up" commands above the shipped pace)
VARIANTS: dict[str, tuple[float, int]] = {
    "walk_20dB": (20.0, 0), "walk_10dB": (10.0, 0), "walk_5dB": (5.0, 0),
    "faster_10dB": (10.0, 2),
}


def to_int16(x: np.ndarray, peak: float = PEAK) -> np.ndarray:
    m = float(np.abs(x).max())
    return np.clip(np.round(x * (peak * 32767 / m if m > 0 else 1.0)), -32768,
                   32767).astype(np.int16)


def render(row: ManifestRow, snr_db: float, gait: Gait, rng: np.random.Generator,
           out: Path) -> ManifestRow:
    """``row``'s file after ``LEAD_S`` of walking, the motors under it at ``snr_db`` (against
    the speech's active level, as the eval set mixes)."""
    speech = read_wav(row.wav).astype(np.float64)
    placed = np.concatenate((np.zeros(int(LEAD_S * SAMPLE_RATE_HZ)), speech))
    noise = walking_noise(len(placed), gait, rng)
    gain = np.sqrt(active_power(speech) / 10 ** (snr_db / 10.0))
    dst = out / row.wav.name
    write_wav(dst, to_int16(placed + gain * noise))
    end = None if row.speech_end_s is None else row.speech_end_s + LEAD_S
    return ManifestRow(dst, row.transcript, row.intent, row.condition, end, row.voice)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    evalset_arguments(ap, list(VARIANTS))
    ap.add_argument("--verbose", action="store_true",
                    help="the engine's log, each file's name before it")
    args = ap.parse_args()
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="    %(message)s")
        logging.getLogger("transitions").setLevel(logging.WARNING)
    manifests = split_manifests(args)
    evaluator = FileEvaluator(pipeline_on_one_core(args))
    gaits = {ups: steady_gait(30.0, speed_ups=ups) for ups in sorted({u for _, u in
                                                                      VARIANTS.values()})}
    for split, path in manifests.items():
        rows = [r for r in read_manifest(path)
                if (r.condition == "clean" and r.intent in WALKING_INTENTS)
                or r.condition in ("distractor_speech", "distractor_after_wake")]
        print(f"{args.engine} {split}: {sum(r.intent is not None for r in rows)} clean "
              f"commands said while walking ({', '.join(WALKING_INTENTS)}), "
              f"{sum(r.intent is None for r in rows)} distractors", flush=True)
        print(f"  {'variant':12s} {'IER':>16s} {'stops missed':>13s} {'FA after wake':>14s} "
              f"{'FA no wake':>11s} {'p50 / p95 ms':>14s}")
        for name in args.variants:
            snr_db, ups = VARIANTS[name]
            rng = np.random.default_rng(int(snr_db) * 10 + ups)  # one seed per variant
            t = VariantTally()
            with tempfile.TemporaryDirectory() as tmp:
                for row in rows:
                    if args.verbose:
                        print(f"    file {row.wav.name}", flush=True)
                    t.add(row, evaluator.run(render(row, snr_db, gaits[ups], rng, Path(tmp))))
            m = t.commands.metrics()
            p50, p95 = m["latency_ms_p50"], m["latency_ms_p95"]
            print(f"  {name:12s} {100 * (m['ier'] or 0):5.1f} % ({t.commands.intent_errors:2d}/"
                  f"{t.commands.commands}) {t.stops.intent_errors:6d}/{t.stops.commands:<6d} "
                  f"{t.after_wake.false_activations:5d}/{t.after_wake.distractors:<8d} "
                  f"{t.other.false_activations:4d}/{t.other.distractors:<6d} "
                  f"{p50 or 0:6.0f} / {p95 or 0:4.0f}", flush=True)
            for line in t.wrong:
                print(f"      fired: {line}")
        fired_alone = motors_alone(evaluator, gaits)
        print(f"  motors alone ({MOTORS_ALONE_S:g} s, {len(gaits) * 3} starts): fired "
              f"{fired_alone or 'nothing'}", flush=True)
    return 0


def motors_alone(evaluator: FileEvaluator, gaits: dict[int, Gait]) -> list[str]:
    """The motors with nobody speaking, at each pace from three starts: what fired."""
    fired: list[str] = []
    rng = np.random.default_rng(99)
    with tempfile.TemporaryDirectory() as tmp:
        for ups, gait in gaits.items():
            for k in range(3):
                dst = Path(tmp) / f"motors-{ups}-{k}.wav"
                noise = walking_noise(int(MOTORS_ALONE_S * SAMPLE_RATE_HZ), gait, rng)
                write_wav(dst, to_int16(noise, peak=0.3))  # the eval set's noise-only level
                trial = evaluator.run(ManifestRow(dst, "", None, "distractor_nonspeech",
                                                  None, ""))
                fired += trial.fired
    return fired


if __name__ == "__main__":
    raise SystemExit(main())
