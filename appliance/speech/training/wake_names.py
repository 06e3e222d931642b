"""``make wake-name-check``: the whisper engine's wake word name check (``wake_name_check``).

    python -m appliance.speech.training.wake_names [--out out/train_speech]
                                                   [--model-dir DIR] [--seed 1]

1. Every training voice (``data.TRAIN_VOICES``) says commands after the wake word (the
   positives) and the same commands after a name that sounds like it ("Rob, walk forward",
   "Robin stand up"), after another word ("listen, sit down") or alone (the negatives), at a
   random rate and pitch, each augmented twice like the command model's clips (one mostly
   clean, one in noise).
2. Each clip goes through Whisper's encoder, and "Robot, <the rest>." is aligned to it
   without the prompt, as the engine aligns what Whisper wrote for it: the check's features
   are the states around the end of that first word (``junction_features``).
3. The same for the evaluation set's ``tune`` voices, with another seed.
4. A one-hidden-layer network (scikit-learn, fixed seed) learns the two classes.
5. The threshold is ``THRESHOLD``, chosen on the tune voices (docs/speech.md); the summary
   prints what it takes and refuses of the tune clips.

The names are not the sentences of ``benchmarks/speech_near_misses.py --no-wake``: its
"Roberta" and "nobody" are in no training sentence, and none of its sentences is said as
it stands (other commands after its names). Deterministic for a seed; about 10 min here
(586 s on 2 cores).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import random
import re
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from appliance.speech.training import augment
from appliance.speech.training.corpus import EVERYDAY, command_phrases
from appliance.speech.training.data import TRAIN_VOICES, babble_bank, vary
from appliance.speech.tts import SynthesizerMissing, Voice, check_installed, synthesize
from appliance.speech.wake_name_check import (
    FEATURE_DIM,
    SHIPPED_DIR,
    WakeNameCheck,
    first_word_frames,
    junction_features,
)
from appliance.speech.whisper_model import WhisperModel, weights_sha256

#: Names and words that sound like "robot" at its start or its end.
NAMES = ("Rob", "Robert", "Robin", "Bobby", "Robbie", "Bob", "Roger", "Rodney", "Toby",
         "Ruby", "Rover", "Roland", "Rowan", "Hobart", "Robson", "Ronnie", "Rosie", "Rabbit",
         "Probably", "Robe", "Rowboat", "Hobbit", "Row")
#: Ordinary words before a command (a bystander talking to someone else).
LEADS = ("listen", "dad", "right", "sorry", "look", "come on", "alright", "so", "okay",
         "please", "honey", "now then")
#: Only where the text begins with the wake word is the check asked ("Okay, robot, ..." is
#: not), so the positives begin with it.
WAKE_LEADS = ("{w}, ", "{w} ", "{w}, ", "{w}... ", "{w}, please ")
PER_VOICE = {"wake_command": 14, "wake_other": 3, "name_command": 12, "name_other": 2,
             "lead_command": 3, "bare_command": 2}
#: Chosen on the tune voices: the eval set's motion commands whose text began with the wake
#: word against the --no-wake benchmark's motions behind a sound-alike, offline on the same
#: audio (docs/speech.md). At 0.05: 3 of the 5 sound-alikes the names' check leaves refused,
#: 24 of 916 commands lost (none clean; most in babble at 0-5 dB); 0.02: 1 of 5, 21; 0.1: 3,
#: 38. On the tune clips it misses about 3 % of the wake word's.
THRESHOLD = 0.05
HIDDEN_UNITS = 32


def sample_texts(intents: Mapping[str, Sequence[str]], wake_word: str, rng: random.Random,
                 per_voice: Mapping[str, int] = PER_VOICE) -> list[tuple[str, int, str]]:
    """(text, 1 for the wake word, kind) of one voice."""
    phrases = [p for ps in command_phrases(intents).values() for p in ps]
    out: list[tuple[str, int, str]] = []
    for _ in range(per_voice["wake_command"]):
        out.append((rng.choice(WAKE_LEADS).format(w=wake_word) + rng.choice(phrases), 1,
                    "wake_command"))
    for _ in range(per_voice["wake_other"]):
        out.append((f"{wake_word}, {rng.choice(EVERYDAY)}", 1, "wake_other"))
    for _ in range(per_voice["name_command"]):
        sep = rng.choice((", ", " ", ", "))
        out.append((rng.choice(NAMES) + sep + rng.choice(phrases), 0, "name_command"))
    for _ in range(per_voice["name_other"]):
        out.append((f"{rng.choice(NAMES)}, {rng.choice(EVERYDAY)}", 0, "name_other"))
    for _ in range(per_voice["lead_command"]):
        out.append((f"{rng.choice(LEADS)}, {rng.choice(phrases)}", 0, "lead_command"))
    for _ in range(per_voice["bare_command"]):
        out.append((rng.choice(phrases), 0, "bare_command"))
    return out


def as_written(text: str, label: int, wake_word: str = "robot") -> str:
    """What Whisper writes for a clip, read by the check: the wake word, then the rest (a
    name or another word before the command is written as the wake word, which is the case
    the check exists for)."""
    t = text.strip()
    if label == 1:
        rest = re.sub(rf"^{wake_word}[,.]*\s*", "", t, flags=re.IGNORECASE)
    else:
        first = t.split()[0]
        rest = t[len(first):].lstrip(", ") if first[0].isupper() or first.endswith(",") else t
    return f"{wake_word.capitalize()}, {rest.rstrip('.?! ')}."


def clip_features(model: WhisperModel, clip: np.ndarray, text: str) -> np.ndarray:
    """The check's features of an int16 clip Whisper would write as ``text``."""
    states, unprompted, frames = model.aligned_states(clip.astype(np.float32) / 32768.0, text)
    first = first_word_frames(unprompted, frames)
    return junction_features(states, first[1] if first else 0)


def _worker(job: tuple) -> tuple[np.ndarray, list[int], list[dict]]:
    voice, intents, wake_word, seed = job
    model = WhisperModel()
    rng = random.Random(f"wake-names:{seed}:{voice.engine}:{voice.name}")
    nrng = np.random.default_rng(rng.getrandbits(63))
    feats: list[np.ndarray] = []
    labels: list[int] = []
    records: list[dict] = []
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        babble = babble_bank(seed, tmp)
        for text, label, kind in sample_texts(intents, wake_word, rng):
            spoken = vary(voice, rng)
            speech = synthesize(spoken, text, tmp)
            for copy in range(2):
                aug = augment.draw(nrng, noisy=copy == 1)
                clip = augment.apply(speech, aug, nrng, babble)
                feats.append(clip_features(model, clip, as_written(text, label, wake_word)))
                labels.append(label)
                records.append({"synth": voice.engine, "voice": voice.name, "text": text,
                                "kind": kind, "speed_wpm": spoken.speed_wpm,
                                "pitch": spoken.pitch, **aug.as_dict()})
    return np.stack(feats), labels, records


def build(voices: Sequence[Voice], intents: Mapping[str, Sequence[str]], wake_word: str,
          seed: int, processes: int) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Features, labels and records of every clip, in voice order."""
    check_installed({v.engine for v in voices})
    jobs = [(v, dict(intents), wake_word, seed) for v in voices]
    if processes > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(processes) as pool:
            results = list(pool.imap(_worker, jobs))
    else:
        results = [_worker(j) for j in jobs]
    x = np.concatenate([f for f, _, _ in results])
    y = np.array([lab for _, labs, _ in results for lab in labs])
    return x, y, [r for _, _, recs in results for r in recs]


def fit(x: np.ndarray, y: np.ndarray, seed: int) -> WakeNameCheck:
    from sklearn.neural_network import MLPClassifier

    mean = x.mean(axis=0)
    scale = x.std(axis=0) + 1e-3
    clf = MLPClassifier(hidden_layer_sizes=(HIDDEN_UNITS,), alpha=1.0, max_iter=300,
                        random_state=seed)
    clf.fit((x - mean) / scale, y)
    layers = tuple((w.astype(np.float32), b.astype(np.float32))
                   for w, b in zip(clf.coefs_, clf.intercepts_, strict=True))
    return WakeNameCheck(mean.astype(np.float32), scale.astype(np.float32), layers, THRESHOLD,
                         weights_sha256())


def report(check: WakeNameCheck, x: np.ndarray, y: np.ndarray, records: list[dict]
           ) -> dict[str, float]:
    """Per kind of clip: the share the check calls the wake word."""
    p = np.asarray(check.probability(x)) >= check.threshold
    kinds = collections.defaultdict(list)
    for took, r in zip(p, records, strict=True):
        kinds[r["kind"]].append(bool(took))
    return {k: round(float(np.mean(v)), 4) for k, v in sorted(kinds.items())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/train_speech"))
    ap.add_argument("--model-dir", type=Path, default=SHIPPED_DIR)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--processes", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--reuse-features", action="store_true")
    args = ap.parse_args(argv)
    from appliance.speech.evaluation.evalset import TUNE_VOICES
    from appliance.speech.nlu import default_dataset_path, load_dataset

    t0 = time.monotonic()
    intents = {k: list(v) for k, v in load_dataset(default_dataset_path()).intents.items()}
    cache = args.out / "wake_names_features.npz"
    try:
        if args.reuse_features and cache.is_file():
            z = np.load(cache, allow_pickle=False)
            x, y, xt, yt = z["x"], z["y"], z["xt"], z["yt"]
            tune_records = [json.loads(line) for line in
                            (args.out / "wake_names_tune.jsonl").read_text().splitlines()]
            n_train = len(y)
        else:
            x, y, records = build(TRAIN_VOICES, intents, "robot", args.seed, args.processes)
            print(f"wake names: {len(y)} training clips after {time.monotonic() - t0:.0f} s",
                  flush=True)
            xt, yt, tune_records = build(TUNE_VOICES, intents, "robot", args.seed + 1000,
                                         args.processes)
            args.out.mkdir(parents=True, exist_ok=True)
            np.savez(cache, x=x, y=y, xt=xt, yt=yt)
            for name, recs in (("wake_names_train.jsonl", records),
                               ("wake_names_tune.jsonl", tune_records)):
                (args.out / name).write_text("".join(json.dumps(r, sort_keys=True) + "\n"
                                                     for r in recs))
            n_train = len(y)
    except SynthesizerMissing as exc:
        print(f"wake-name-check: {exc}", file=sys.stderr)
        return 2
    if x.shape[1:] != (FEATURE_DIM,):
        print("wake-name-check: cached features are of another format; run without "
              "--reuse-features", file=sys.stderr)
        return 2
    check = fit(x, y, args.seed)
    summary = {"clips": n_train, "tune_clips": len(yt), "threshold": check.threshold,
               "taken_for_the_wake_word_on_tune": report(check, xt, yt, tune_records),
               "seconds": round(time.monotonic() - t0)}
    training = {"seed": args.seed, "names": list(NAMES), "leads": list(LEADS),
                "per_voice": PER_VOICE, "hidden_units": HIDDEN_UNITS,
                "voices": [f"{v.engine}:{v.name}" for v in TRAIN_VOICES],
                "tune_voices": [f"{v.engine}:{v.name}" for v in TUNE_VOICES]}
    check = WakeNameCheck(check.mean, check.scale, check.layers, check.threshold,
                          check.whisper_weights_sha256, {"training": training, "summary": summary})
    path = check.save(args.model_dir)
    print(json.dumps(summary, indent=1))
    print(f"wrote {path} ({time.monotonic() - t0:.0f} s in all)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
