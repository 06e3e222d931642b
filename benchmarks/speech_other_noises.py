"""The eval set's clean files in noises that no choice of the engines was made on.

The eval set has three noises: a fan, six-talker babble and mains hum (held-out only), and
every threshold of the engines was chosen on the first two. A wearer's home has others. This
mixes a split's clean commands and its clean distractors (with and without the wake word)
with four more, each at 10 and 5 dB under the speech's active level (as the eval set mixes,
``evalset.active_power``), and plays each noise alone too:

- ``pink``: stationary 1/f noise, flatter than the fan's roar and without its blade tones
  (rain, a shower, an air conditioner);
- ``music``: a radio in the room, made here: chords, a bass line, a melody of harmonic
  tones and a drum kit at 120 beats a minute, in a random key. No words: a song's words
  would be babble;
- ``clatter``: a kitchen: clicks and ringing metal at random times, about 2.5 a second, their
  levels spread over 12 dB. At 10 dB by power the loudest of them is far over the speech;
- ``street``: low rumble with cars passing (band-limited noise swelling over 1.5-3 s).

It prints, per variant, the intent error rate of the commands and of the stops among them,
the false activations of the distractors and of the noise alone, and how many files fired a
command other than stop that was not said ("not stop": a motion or a change of it where a
stop would only hold), next to the same files without noise, from one run on one core.
Nothing is chosen on it: it shows where the engine stands in noise it never met.

    python benchmarks/speech_other_noises.py [--engine whisper] [--split tune|heldout|both]
        [--cpu N] [--evalset out/speech_evalset] [--variants NAME ...] [--config FILE]

The eval set must exist (``make speech-evalset``).
"""

from __future__ import annotations

import argparse
import tempfile
import zlib
from pathlib import Path

import numpy as np
from speech_near_misses import pipeline_on_one_core
from speech_recording_conditions import VariantTally, evalset_arguments, split_manifests

from appliance.speech.capture import SAMPLE_RATE_HZ, read_wav, write_wav
from appliance.speech.evaluation.evalset import active_power, to_int16_at_peak
from appliance.speech.evaluation.household_noise import NOISES, normalized
from appliance.speech.evaluation.runner import FileEvaluator
from appliance.speech.evaluation.scoring import ManifestRow, read_manifest

NOISE_ALONE_S = 4.0
NOISE_ALONE_FILES = 6  # per noise and split
SNRS_DB = (10.0, 5.0)
VARIANTS = ["unchanged", *(f"{k}_{s:g}dB" for k in NOISES for s in SNRS_DB)]


def _rng(variant: str, name: str) -> np.random.Generator:
    """The same noise for a file in every run (a seed from the variant and the file)."""
    return np.random.default_rng(zlib.crc32(f"{variant}/{name}".encode()))


def mixed(row: ManifestRow, kind: str, snr_db: float, out: Path) -> ManifestRow:
    """``row``'s file with ``kind`` noise ``snr_db`` under its speech's active power."""
    clean = read_wav(row.wav).astype(np.float64)
    noise = normalized(NOISES[kind](len(clean), _rng(f"{kind}{snr_db:g}", row.wav.name)))
    gain = np.sqrt(active_power(clean) / 10 ** (snr_db / 10))
    dst = out / row.wav.name
    write_wav(dst, to_int16_at_peak(clean + gain * noise))
    return ManifestRow(dst, row.transcript, row.intent, row.condition, row.speech_end_s,
                       row.voice)


def noise_alone(kind: str, split: str, out: Path) -> list[ManifestRow]:
    """The noise by itself, at the level a noisy file of the eval set would have it."""
    rows = []
    for i in range(NOISE_ALONE_FILES):
        x = normalized(NOISES[kind](int(NOISE_ALONE_S * SAMPLE_RATE_HZ), _rng(kind, f"{split}{i}")))
        dst = out / f"{kind}-alone-{i}.wav"
        write_wav(dst, to_int16_at_peak(x, 0.3))  # as the eval set's noise-only files
        rows.append(ManifestRow(dst, "", None, "noise_alone"))
    return rows


def is_clean(row: ManifestRow) -> bool:
    """A clean command or a clean distractor: the eval set mixes every odd distractor of a
    voice with noise already (``evalset.generate_items``), and those are left out."""
    if row.condition == "clean" or row.condition == "distractor_after_wake":
        return True
    if row.condition != "distractor_speech":
        return False
    stem = row.wav.stem
    return stem[-2:].isdigit() and int(stem[-2:]) % 2 == 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    evalset_arguments(ap, VARIANTS)
    args = ap.parse_args()
    manifests = split_manifests(args)
    evaluator = FileEvaluator(pipeline_on_one_core(args))
    for split, path in manifests.items():
        rows = [r for r in read_manifest(path) if is_clean(r)]
        print(f"{args.engine} {split}: {sum(r.intent is not None for r in rows)} clean "
              f"commands, {sum(r.intent is None for r in rows)} clean distractors, "
              f"{NOISE_ALONE_FILES} x {NOISE_ALONE_S:g} s of each noise alone", flush=True)
        print(f"  {'variant':14s} {'IER':>16s} {'stop IER':>9s} {'FA after wake':>14s} "
              f"{'FA no wake':>11s} {'alone':>6s} {'not stop':>9s} {'p50 / p95 ms':>14s}")
        for name in args.variants:
            tally = VariantTally()
            alone = VariantTally()
            with tempfile.TemporaryDirectory() as tmp:
                for row in rows:
                    if name != "unchanged":
                        kind, snr = name.rsplit("_", 1)
                        row = mixed(row, kind, float(snr.removesuffix("dB")), Path(tmp))
                    tally.add(row, evaluator.run(row))
                if name != "unchanged" and name.endswith(f"_{SNRS_DB[0]:g}dB"):
                    for row in noise_alone(name.rsplit("_", 1)[0], split, Path(tmp)):
                        alone.add(row, evaluator.run(row))
            m = tally.commands.metrics()
            p50, p95 = m["latency_ms_p50"], m["latency_ms_p95"]
            fa_alone = (f"{alone.other.false_activations}/{alone.other.distractors}"
                        if alone.other.distractors else "-")
            stops = tally.stops.metrics()["ier"]
            print(f"  {name:14s} {100 * (m['ier'] or 0):5.1f} % ({tally.commands.intent_errors:2d}/"
                  f"{tally.commands.commands}) {100 * (stops or 0):7.1f} % "
                  f"{tally.after_wake.false_activations:5d}/"
                  f"{tally.after_wake.distractors:<8d} {tally.other.false_activations:4d}/"
                  f"{tally.other.distractors:<6d} {fa_alone:>6s} "
                  f"{tally.not_stop + alone.not_stop:9d} {p50:6.0f} / {p95:4.0f}", flush=True)
            for line in tally.wrong + alone.wrong:
                print(f"      fired: {line}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
