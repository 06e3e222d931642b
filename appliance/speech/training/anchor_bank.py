"""The anchor bank: pooled features of a small, fixed sample of the training voices' clips,
shipped with the command model so that a wearer's adaptation (``appliance.speech.adaptation``)
can run on the Pi without the training set.

Why it exists: a wearer gives some thirty takes. A head fitted on those alone knows nothing
about everything the wearer did not say (other sentences, "robot" + a question, bare
commands, noise), and would fire on it. Fitted on the wearer's takes *and* these 53 voices'
clips, it learns the wearer's voice for the commands while the bank keeps every class's
boundaries where the generic model had them.

    python -m appliance.speech.training.anchor_bank [--out DIR] [--seed 3] [--processes 2]

Deterministic for a seed; its own seed, so it shares no utterance draw with the model's
training run (the voices are the same: the bank stands for the same training population).
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from appliance.speech.command_model import FEATURE_DIM, SHIPPED_MODEL_DIR
from appliance.speech.speech_embedding import EMBEDDING_SHA256, MEL_SHA256

BANK_NAME = "anchor_bank.npz"
BANK_MANIFEST = "anchor_bank.json"
BANK_FORMAT = 1
#: Per training voice: a fifth of the model's own corpus, still every class.
PER_VOICE_BANK = {"n_wake_per_intent": 2, "n_bare_per_intent": 1, "n_wake_only": 2,
                  "n_wake_other": 8, "n_none": 8}


class AnchorBankError(RuntimeError):
    """The bank is missing, corrupt or of another front end: one line, no traceback."""


@dataclass(frozen=True)
class AnchorBank:
    features: np.ndarray  # (n, FEATURE_DIM) float32
    labels: tuple[str, ...]
    voices: np.ndarray  # (n,) index into the manifest's voice list: splits go by whole voice


def load_anchor_bank(directory: Path | None = None) -> AnchorBank:
    d = directory or SHIPPED_MODEL_DIR
    mpath, bpath = d / BANK_MANIFEST, d / BANK_NAME
    try:
        meta = json.loads(mpath.read_text(encoding="utf-8"))
        digest = hashlib.sha256(bpath.read_bytes()).hexdigest()
    except FileNotFoundError as exc:
        raise AnchorBankError(f"anchor bank missing: {exc.filename} (make speech-anchor-bank "
                              "builds it)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AnchorBankError(f"anchor bank {mpath} unreadable: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format_version") != BANK_FORMAT:
        raise AnchorBankError(f"anchor bank {mpath}: format version "
                              f"{meta.get('format_version') if isinstance(meta, dict) else None!r}"
                              f", this software reads {BANK_FORMAT}")
    if digest != meta.get("sha256"):
        raise AnchorBankError(f"anchor bank {bpath} does not match the sha256 in {mpath.name}")
    front = meta.get("front_end") or {}
    if (front.get("melspectrogram_sha256") != MEL_SHA256
            or front.get("embedding_model_sha256") != EMBEDDING_SHA256):
        raise AnchorBankError(f"anchor bank {mpath} was made with another front end")
    try:
        with np.load(bpath, allow_pickle=False) as z:
            x = np.asarray(z["x"], dtype=np.float32)
            labels = tuple(str(s) for s in z["y"])
            voices = np.asarray(z["v"], dtype=np.int32)
    except Exception as exc:  # zipfile/ValueError/KeyError: all mean "not this file"
        raise AnchorBankError(f"anchor bank {bpath} unreadable: {exc}") from None
    if x.ndim != 2 or x.shape[1] != FEATURE_DIM or len(labels) != x.shape[0] \
            or voices.shape != (x.shape[0],) or not np.all(np.isfinite(x)):
        raise AnchorBankError(f"anchor bank {bpath} is inconsistent")
    return AnchorBank(x, labels, voices)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=SHIPPED_MODEL_DIR)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--processes", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args(argv)
    from appliance.speech.nlu import default_dataset_path, load_dataset
    from appliance.speech.training.data import TRAIN_VOICES, build_features
    from appliance.speech.tts import SynthesizerMissing

    t0 = time.monotonic()
    dataset = load_dataset(default_dataset_path())
    intents = {k: list(v) for k, v in dataset.intents.items()}
    try:
        x, labels, records = build_features(TRAIN_VOICES, intents, "robot", args.seed,
                                      processes=args.processes, per_voice=PER_VOICE_BANK)
    except SynthesizerMissing as exc:
        print(f"anchor-bank: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    bank = args.out / BANK_NAME
    # float16 halves the file (3 MB); the features are standardised before use, and the
    # rounding (1e-3 relative) is far below the augmentation's variation.
    names = [f"{v.engine}:{v.name}" for v in TRAIN_VOICES]
    voice_index = np.array([names.index(f"{r['synth']}:{r['voice']}") for r in records],
                           dtype=np.int32)
    np.savez_compressed(bank, x=x.astype(np.float16), y=np.array(labels),
                        v=voice_index)
    meta = {
        "format_version": BANK_FORMAT, "seed": args.seed, "clips": len(labels),
        "per_voice": PER_VOICE_BANK, "voices": names,
        "per_label": dict(sorted(collections.Counter(labels).items())),
        "sha256": hashlib.sha256(bank.read_bytes()).hexdigest(),
        "front_end": {"melspectrogram_sha256": MEL_SHA256,
                      "embedding_model_sha256": EMBEDDING_SHA256},
        "seconds": round(time.monotonic() - t0),
    }
    (args.out / BANK_MANIFEST).write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    print(f"anchor bank: {len(labels)} clips of {len(TRAIN_VOICES)} voices in "
          f"{meta['seconds']} s -> {bank}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
