"""Synthetic enrollment takes: a TTS voice answering the enrollment script, written as the
``exovoice enroll --from-dir`` folder a therapist would bring. For tests and benchmarks only.

The takes are made *separately* from the evaluation set's files of the same voice: their own
seed, a speaking rate and pitch drawn per take (the evaluation set uses the voice's own), a
room tone of their own (the evaluation set's noises are fan, babble and hum), their own lead
and tail pauses and levels. The same words can occur (the eval set says "robot, stand up"
too): that is the point of enrollment, but it is never the same audio.

    python -m appliance.speech.enrollment_synth OUT_DIR --voice flite:slt [--seed 100]
"""

from __future__ import annotations

import argparse
import csv
import random
import tempfile
from pathlib import Path

import numpy as np

from appliance.speech.capture import SAMPLE_RATE_HZ, to_pcm16, write_wav
from appliance.speech.enrollment import BACKGROUND_S, enrollment_script
from appliance.speech.tts import Voice, synthesize


def room_tone(n: int, rng: np.random.Generator) -> np.ndarray:
    """A quiet room: pink-ish noise with a faint ventilation tone (unit RMS)."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / SAMPLE_RATE_HZ)
    f[0] = f[1]
    spec *= (f / 200.0) ** -0.5
    x = np.fft.irfft(spec, n)
    x /= np.std(x) + 1e-12
    x += 0.2 * np.sin(2 * np.pi * rng.uniform(55, 75) * np.arange(n) / SAMPLE_RATE_HZ)
    return x / (np.std(x) + 1e-12)


def parse_voice(spec: str) -> Voice:
    engine, _, name = spec.partition(":")
    return Voice(engine, name)


def write_synthetic_takes(voice: Voice, out_dir: Path, *, seed: int = 100, takes: int = 3,
                          wake_word: str = "robot", background_dbfs: float = -58.0) -> Path:
    rng = random.Random(f"{seed}:{voice.engine}:{voice.name}")
    nrng = np.random.default_rng(rng.getrandbits(63))
    out_dir.mkdir(parents=True, exist_ok=True)
    noise_rms = 32768.0 * 10 ** (background_dbfs / 20)
    rows = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for step in enrollment_script(takes, wake_word):
            if step.kind == "background":
                n = int(BACKGROUND_S * SAMPLE_RATE_HZ)
                x = room_tone(n, nrng) * noise_rms
            else:
                spoken = Voice(voice.engine, voice.name, rng.randint(135, 190),
                               rng.randint(40, 60)) if voice.engine not in ("espeak", "mbrola") \
                    else Voice(voice.engine, voice.name, rng.randint(130, 190),
                               rng.randint(30, 70))
                speech = synthesize(spoken, step.text, tmp).astype(np.float64)
                speech *= 32768.0 * 10 ** (rng.uniform(-14.0, -5.0) / 20) / (
                    np.abs(speech).max() + 1e-9)
                lead = int(rng.uniform(0.4, 0.9) * SAMPLE_RATE_HZ)
                tail = int(rng.uniform(0.5, 1.0) * SAMPLE_RATE_HZ)
                x = np.concatenate([np.zeros(lead), speech, np.zeros(tail)])
                x += room_tone(len(x), nrng) * noise_rms
            name = f"{step.key}.wav"
            write_wav(out_dir / name, to_pcm16(x))
            rows.append((name, step.key))
    manifest = out_dir / "manifest.csv"
    with manifest.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["wav", "key"])
        w.writerows(rows)
    return manifest


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("--voice", required=True, help="synthesizer:voice, e.g. flite:slt")
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--takes", type=int, default=3)
    args = ap.parse_args(argv)
    print(write_synthetic_takes(parse_voice(args.voice), args.out_dir, seed=args.seed,
                                takes=args.takes))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
