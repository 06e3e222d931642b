"""``make train-speech``: generate the synthetic training set and train the command model.

    python -m appliance.speech.training [--out out/train_speech] [--model-dir DIR]
                                        [--seed 1] [--processes 2] [--reuse-features]

1. Every training voice (``data.TRAIN_VOICES``) says its share of the corpus at a random
   rate and pitch; each utterance is augmented twice (one copy mostly clean, one in noise at
   -3..20 dB SNR, some reverberant, all at random levels and pauses) and turned into pooled
   embedding features by the appliance's own front end.
2. The same for the evaluation set's ``tune`` voices (other voices of the same synthesizers).
3. A one-hidden-layer network (scikit-learn, fixed seed) learns the classes from (1).
4. A wake word verifier (a small binary head over the first time segment only) learns whether
   the utterance starts with the wake word; its threshold lets at most 5 % of the tune
   voices' utterances without it through.
5. Per intent, the threshold is the lowest probability at which the tune voices' non-commands
   fire that intent at most ``--max-fa`` of the time (stricter for commands that start a
   motion than for "stop", which must be the most reliably heard).
6. Weights, manifest (with checksums) and the gzipped training manifest go into the package.

Deterministic for a seed: the same voices, texts, rates, noises and initial weights.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import gzip
import hashlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from appliance.speech.command_model import (
    FEATURE_DIM,
    NONE,
    SHIPPED_MODEL_DIR,
    WAKE_FEATURES,
    WAKE_ONLY,
    WAKE_OTHER,
    CommandModel,
)
from appliance.speech.training.data import TRAIN_VOICES, build_features, write_manifest
from appliance.speech.tts import SynthesizerMissing

#: Commands that start a motion must be at least as hard to trigger falsely as "stop" is easy
#: to trigger: a false "stop" ends in a controlled hold, a false "walk" moves the wearer.
MOTION_MAX_FA = 0.002
STOP_MAX_FA = 0.01
MOTION_MIN_THRESHOLD = 0.5
STOP_MIN_THRESHOLD = 0.3
HIDDEN_UNITS = 256
WAKE_HIDDEN_UNITS = 64
WAKE_MAX_FA = 0.05


def canonical_phrases(intents: dict[str, list[str]], max_words: int = 2) -> dict[str, str]:
    """Per intent, its first phrase of at most ``max_words`` words (the grammar's limit, so
    the vocabulary holds it): what the engine reports when it hears the intent."""
    out = {}
    for intent, phrases in intents.items():
        short = [p for p in phrases if len(p.split()) <= max_words]
        out[intent] = (short or phrases)[0]
    return out


def fit(x: np.ndarray, labels: list[str], classes: list[str], seed: int
        ) -> tuple[np.ndarray, np.ndarray, tuple[tuple[np.ndarray, np.ndarray], ...]]:
    from sklearn.neural_network import MLPClassifier

    mean = x.mean(axis=0)
    scale = x.std(axis=0) + 1e-3
    xs = (x - mean) / scale
    y = np.array([classes.index(lab) for lab in labels])
    # Balance the classes by repetition (MLPClassifier has no class weights).
    rng = np.random.default_rng(seed)
    counts = np.bincount(y, minlength=len(classes))
    target = int(counts.max())
    idx = np.concatenate([rng.choice(np.nonzero(y == c)[0], target, replace=True)
                          if counts[c] else np.zeros(0, int) for c in range(len(classes))])
    rng.shuffle(idx)
    clf = MLPClassifier(hidden_layer_sizes=(HIDDEN_UNITS,), alpha=1e-3, batch_size=256,
                        learning_rate_init=1e-3, max_iter=40, random_state=seed,
                        early_stopping=False, tol=1e-5, n_iter_no_change=40)
    clf.fit(xs[idx], y[idx])
    if list(clf.classes_) != list(range(len(classes))):
        raise RuntimeError("a class has no training examples")
    layers = tuple((w.astype(np.float32), b.astype(np.float32))
                   for w, b in zip(clf.coefs_, clf.intercepts_, strict=True))
    return mean.astype(np.float32), scale.astype(np.float32), layers


def fit_wake_verifier(x: np.ndarray, labels: list[str], seed: int
                      ) -> tuple[np.ndarray, np.ndarray, tuple[tuple[np.ndarray, np.ndarray], ...]]:
    """A binary head over the first time segment only: does the utterance start with the
    wake word (wake:*, wake_only, wake_other) or not (bare commands, none)."""
    from sklearn.neural_network import MLPClassifier

    xw = x[:, WAKE_FEATURES]
    mean = xw.mean(axis=0)
    scale = xw.std(axis=0) + 1e-3
    y = np.array([lab.startswith("wake") for lab in labels])
    clf = MLPClassifier(hidden_layer_sizes=(WAKE_HIDDEN_UNITS,), alpha=1.0, max_iter=30,
                        random_state=seed)
    clf.fit((xw - mean) / scale, y)
    layers = tuple((w.astype(np.float32), b.astype(np.float32))
                   for w, b in zip(clf.coefs_, clf.intercepts_, strict=True))
    return mean.astype(np.float32), scale.astype(np.float32), layers


def choose_wake_threshold(model: CommandModel, x: np.ndarray, labels: list[str]) -> float:
    """The lowest verifier threshold that lets at most ``WAKE_MAX_FA`` of the tune voices'
    utterances without the wake word through (on its own, before the phrase head)."""
    pw = np.asarray(model.wake_probability(x))
    no_wake = np.array([not lab.startswith("wake") for lab in labels])
    for t in np.round(np.arange(0.5, 0.991, 0.01), 2):
        if (pw[no_wake] >= t).mean() <= WAKE_MAX_FA:
            return float(t)
    return 0.99


def choose_thresholds(model: CommandModel, x: np.ndarray, labels: list[str]
                      ) -> tuple[dict[str, float], dict[str, dict[str, float]]]:
    """Per intent: the lowest threshold meeting its false-accept budget on the tune voices
    (with the wake word verifier applied, as the engine applies it)."""
    p = model.probabilities(x)
    top = p.argmax(axis=1)
    verified = np.asarray(model.wake_probability(x)) >= model.wake_threshold
    grid = np.round(np.arange(0.30, 0.991, 0.01), 2)
    thresholds: dict[str, float] = {}
    report: dict[str, dict[str, float]] = {}
    negative = np.array([not lab.startswith("wake:") for lab in labels])
    for intent in model.intents:
        k = model.classes.index(f"wake:{intent}")
        pos = np.array([lab == f"wake:{intent}" for lab in labels])
        stop = intent == "stop"
        budget = STOP_MAX_FA if stop else MOTION_MAX_FA
        floor = STOP_MIN_THRESHOLD if stop else MOTION_MIN_THRESHOLD
        chosen = 0.99
        for t in grid:
            if t < floor:
                continue
            fires = (top == k) & (p[:, k] >= t) & verified
            if fires[negative].mean() <= budget:
                chosen = float(t)
                break
        fires = (top == k) & (p[:, k] >= chosen) & verified
        thresholds[intent] = chosen
        report[intent] = {"threshold": chosen, "recall": round(float(fires[pos].mean()), 4),
                          "false_accepts": round(float(fires[negative].mean()), 5)}
    return thresholds, report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/train_speech"))
    ap.add_argument("--model-dir", type=Path, default=SHIPPED_MODEL_DIR)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--processes", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--reuse-features", action="store_true",
                    help="train on the features of the previous run in --out")
    args = ap.parse_args(argv)
    from appliance.speech.evaluation.evalset import TUNE_VOICES
    from appliance.speech.nlu import default_dataset_path, load_dataset

    t0 = time.monotonic()
    dataset = load_dataset(default_dataset_path())
    intents = {k: list(v) for k, v in dataset.intents.items()}
    wake = "robot"
    classes = ([NONE, WAKE_ONLY, WAKE_OTHER] + [f"wake:{i}" for i in sorted(intents)]
               + [f"bare:{i}" for i in sorted(intents)])
    synths = collections.Counter(v.engine for v in TRAIN_VOICES)
    print(f"training voices: {len(TRAIN_VOICES)} ({dict(synths)}); tune voices: "
          f"{len(TUNE_VOICES)}; seed {args.seed}; {args.processes} processes", flush=True)
    cache = args.out / "features.npz"
    try:
        if args.reuse_features and cache.is_file():
            z = np.load(cache, allow_pickle=False)
            x, xt = z["x"], z["xt"]
            labels, tune_labels = list(z["y"]), list(z["yt"])
            records: list[dict] = [json.loads(line) for line in
                                   (args.out / "manifest.jsonl").read_text().splitlines()]
        else:
            x, labels, records = build_features(TRAIN_VOICES, intents, wake, args.seed,
                                                processes=args.processes)
            print(f"training features: {x.shape} after {time.monotonic() - t0:.0f} s",
                  flush=True)
            xt, tune_labels, tune_records = build_features(
                TUNE_VOICES, intents, wake, args.seed + 1000, processes=args.processes)
            args.out.mkdir(parents=True, exist_ok=True)
            np.savez(cache, x=x, y=np.array(labels), xt=xt, yt=np.array(tune_labels))
            write_manifest(args.out / "manifest.jsonl", records)
            write_manifest(args.out / "tune_manifest.jsonl", tune_records)
    except SynthesizerMissing as exc:
        print(f"train-speech: {exc}", file=sys.stderr)
        return 2
    if x.shape[1] != FEATURE_DIM:
        print("train-speech: cached features are of another format; run without "
              "--reuse-features", file=sys.stderr)
        return 2
    t_feat = time.monotonic() - t0
    mean, scale, layers = fit(x, labels, classes, args.seed)
    wake_fit = fit_wake_verifier(x, labels, args.seed)
    draft = CommandModel(tuple(classes), canonical_phrases(intents),
                         dict.fromkeys(sorted(intents), 0.5), mean, scale, layers, {},
                         *wake_fit, 0.5)
    wake_threshold = choose_wake_threshold(draft, xt, tune_labels)
    draft = dataclasses.replace(draft, wake_threshold=wake_threshold)
    thresholds, report = choose_thresholds(draft, xt, tune_labels)
    train_acc = float(np.mean(draft.probabilities(x).argmax(1)
                              == np.array([classes.index(lab) for lab in labels])))
    tune_acc = float(np.mean(draft.probabilities(xt).argmax(1)
                             == np.array([classes.index(lab) for lab in tune_labels])))

    manifest_gz = args.model_dir / "training_manifest.jsonl.gz"
    args.model_dir.mkdir(parents=True, exist_ok=True)
    body = "".join(json.dumps(r, sort_keys=True) + "\n" for r in records).encode()
    manifest_gz.write_bytes(gzip.compress(body, compresslevel=9, mtime=0))
    summary = {
        "clips": len(labels), "tune_clips": len(tune_labels),
        "per_label": dict(sorted(collections.Counter(labels).items())),
        "per_synthesizer": dict(sorted(collections.Counter(r["synth"] for r in records)
                                       .items())),
        "noises": dict(sorted(collections.Counter(r["noise"] or "none" for r in records)
                              .items())),
        "train_accuracy": round(train_acc, 4), "tune_accuracy": round(tune_acc, 4),
        "thresholds_on_tune": report,
        "wake_threshold_on_tune": wake_threshold,
        "feature_seconds": round(t_feat), "total_seconds": round(time.monotonic() - t0),
    }
    training = {
        "seed": args.seed, "wake_word": wake,
        "voices": [f"{v.engine}:{v.name}" for v in TRAIN_VOICES],
        "tune_voices": [f"{v.engine}:{v.name}" for v in TUNE_VOICES],
        "hidden_units": HIDDEN_UNITS, "machine": f"{platform.machine()} python "
        f"{platform.python_version()}",
        "manifest": manifest_gz.name,
        "manifest_sha256": hashlib.sha256(manifest_gz.read_bytes()).hexdigest(),
    }
    model = dataclasses.replace(draft, thresholds=thresholds,
                                info={"training": training, "summary": summary})
    path = model.save(args.model_dir)
    print(json.dumps(summary, indent=1))
    print(f"wrote {path} ({time.monotonic() - t0:.0f} s in all)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
