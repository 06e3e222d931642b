"""Was it the wake word, or a name like it? An acoustic second opinion for the Whisper engine.

Whisper is prompted with the wake word ("Robot, X."), so it writes "Rob, walk forward" as
"Robot, walk forward.": the name was said, the wake word has its time in the audio and the
command words their support, and the rival names weighed without the prompt
(``engine_whisper.WAKE_RIVALS``) catch most but not all ("Rob" is the first sound of
"robot"). This check does not read text at all. It hears the utterance's first
``WINDOW_S`` through the pretrained speech embedding (the openWakeWord front end the
``embedding`` engine uses) and a small head trained on synthetic speech to tell "robot, ..."
from "<a name like it>, ..." and "<another word>, ...", the way openWakeWord's detectors are
trained on synthetic negatives that sound like their phrase (``make train-speech``,
``appliance.speech.training.wake_names``).

Where the utterance starts: the first 10 ms frame within ``ONSET_DB`` of the loudest, less
``LEAD_S``. The headset microphone is next to the wearer's mouth, so the wearer is the
loudest thing in it (the same reasoning as the engine's second hearing of the loud stretch).
Training and the appliance cut the window with this one function.

Files (``appliance/speech/data/wake_name_check/``): ``wake_name_check.npz`` (weights, no
pickle) and ``wake_name_check.json`` (format version, threshold, the weights' sha256, the
front end's hashes, the training summary). Inference is numpy: one small network.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from appliance.speech.command_model import forward
from appliance.speech.speech_embedding import (
    EMBEDDING_DIM,
    EMBEDDING_SHA256,
    EMBEDDING_WINDOW_FRAMES,
    MEL_FRAMES_PER_STEP,
    MEL_SHA256,
    SAMPLE_RATE_HZ,
    STEP_SAMPLES,
    FrontEndModels,
    embed_audio,
)

FORMAT_VERSION = 1
SHIPPED_DIR = Path(__file__).resolve().parent / "data" / "wake_name_check"
WEIGHTS_NAME = "wake_name_check.npz"
MANIFEST_NAME = "wake_name_check.json"
FRAME_SAMPLES = 160
ONSET_DB = 15.0
LEAD_S = 0.15
#: "robot" said at 120-200 words a minute takes 0.35-0.6 s; the window holds it and the
#: start of what follows, where "Rob, w-" and "Robert, s-" part from "robot, w-".
WINDOW_S = 1.2
#: Silence before the window, so that the first embeddings (each hears 0.76 s) end inside
#: the start of the speech and the sequence is the same length for every utterance.
PAD_S = 0.56

#: One embedding per 80 ms step once the front end has heard its 76 mel frames (0.76 s).
N_EMBEDDINGS = ((round((PAD_S + WINDOW_S) * SAMPLE_RATE_HZ) // STEP_SAMPLES) * MEL_FRAMES_PER_STEP
                - EMBEDDING_WINDOW_FRAMES) // MEL_FRAMES_PER_STEP + 1
FEATURE_DIM = EMBEDDING_DIM * N_EMBEDDINGS


class WakeNameCheckError(RuntimeError):
    """The check's files are missing, corrupt or of another version: one line."""


def onset_sample(samples: np.ndarray) -> int:
    """The first sample of the window: ``LEAD_S`` before the first 10 ms frame within
    ``ONSET_DB`` of the loudest; 0 for less than one frame."""
    x = np.asarray(samples, dtype=np.float64)
    n = len(x) // FRAME_SAMPLES
    if n == 0:
        return 0
    power = (x[: n * FRAME_SAMPLES].reshape(n, FRAME_SAMPLES) ** 2).mean(axis=1)
    db = 10 * np.log10(power + 1e-3)
    first = int(np.flatnonzero(db >= db.max() - ONSET_DB)[0])
    return max(0, first * FRAME_SAMPLES - round(LEAD_S * SAMPLE_RATE_HZ))


def onset_window(samples: np.ndarray) -> np.ndarray:
    """int16 audio -> ``PAD_S`` of silence and the ``WINDOW_S`` from the onset (zero-padded
    when the utterance is shorter)."""
    x = np.asarray(samples, dtype=np.int16)
    start = onset_sample(x)
    window = x[start : start + round(WINDOW_S * SAMPLE_RATE_HZ)]
    out = np.zeros(round((PAD_S + WINDOW_S) * SAMPLE_RATE_HZ), dtype=np.int16)
    pad = round(PAD_S * SAMPLE_RATE_HZ)
    out[pad : pad + len(window)] = window
    return out


def window_embeddings(models: FrontEndModels, samples: np.ndarray) -> np.ndarray:
    """The embedding sequence of an utterance's onset window, ``N_EMBEDDINGS`` long."""
    e = embed_audio(models, onset_window(samples))
    out = np.zeros((N_EMBEDDINGS, EMBEDDING_DIM), dtype=np.float32)
    out[: min(len(e), N_EMBEDDINGS)] = e[:N_EMBEDDINGS]
    return out


def features_of(embeddings: np.ndarray) -> np.ndarray:
    """The check's features: the window's embeddings in order, as openWakeWord's detectors
    read theirs (the start of "robot" and of "Rob, w-" part only in the order of a few
    80 ms steps, which means over the window lose)."""
    return np.asarray(embeddings, dtype=np.float32).reshape(-1)


def window_features(models: FrontEndModels, samples: np.ndarray) -> np.ndarray:
    return features_of(window_embeddings(models, samples))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True)
class WakeNameCheck:
    mean: np.ndarray
    scale: np.ndarray
    layers: tuple[tuple[np.ndarray, np.ndarray], ...]  # (W, b), ReLU between; one output
    threshold: float  # P(the wake word) under this: a name or another word
    info: dict[str, Any] = field(default_factory=dict)

    def probability(self, features: np.ndarray) -> np.ndarray | float:
        """P(the utterance starts with the wake word) of one feature vector or a batch."""
        x = (np.atleast_2d(features).astype(np.float32) - self.mean) / self.scale
        z = forward(x, self.layers)[:, -1]
        p = 1.0 / (1.0 + np.exp(-np.clip(z, -50.0, 50.0)))
        return float(p[0]) if np.ndim(features) == 1 else p

    def save(self, directory: Path) -> Path:
        directory.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {"mean": self.mean, "scale": self.scale}
        for i, (w, b) in enumerate(self.layers):
            arrays[f"w{i}"] = w.astype(np.float32)
            arrays[f"b{i}"] = b.astype(np.float32)
        weights = directory / WEIGHTS_NAME
        np.savez(weights, **arrays)  # type: ignore[arg-type]
        manifest = {"format_version": FORMAT_VERSION, "n_layers": len(self.layers),
                    "threshold": self.threshold, "feature_dim": FEATURE_DIM,
                    "window": {"onset_db": ONSET_DB, "lead_s": LEAD_S, "window_s": WINDOW_S,
                               "pad_s": PAD_S},
                    "weights_sha256": _sha256(weights),
                    "front_end": {"melspectrogram_sha256": MEL_SHA256,
                                  "embedding_model_sha256": EMBEDDING_SHA256},
                    **self.info}
        path = directory / MANIFEST_NAME
        path.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
        return path


def load_wake_name_check(directory: Path | None = None) -> WakeNameCheck:
    """Load and validate; every failure is a ``WakeNameCheckError`` naming the file."""
    d = directory or SHIPPED_DIR
    mpath, wpath = d / MANIFEST_NAME, d / WEIGHTS_NAME
    try:
        meta = json.loads(mpath.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise WakeNameCheckError(f"wake word name check manifest missing: {mpath} "
                                 "(make train-speech builds it)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise WakeNameCheckError(f"wake word name check manifest {mpath} unreadable: "
                                 f"{exc}") from None
    if not isinstance(meta, dict) or meta.get("format_version") != FORMAT_VERSION:
        raise WakeNameCheckError(f"wake word name check {mpath} is not format version "
                                 f"{FORMAT_VERSION}")
    front = meta.get("front_end") or {}
    window = meta.get("window") or {}
    if (front.get("melspectrogram_sha256") != MEL_SHA256
            or front.get("embedding_model_sha256") != EMBEDDING_SHA256
            or window != {"onset_db": ONSET_DB, "lead_s": LEAD_S, "window_s": WINDOW_S,
                          "pad_s": PAD_S} or meta.get("feature_dim") != FEATURE_DIM):
        raise WakeNameCheckError(f"wake word name check {mpath} was trained on another "
                                 "front end or window")
    if not wpath.is_file():
        raise WakeNameCheckError(f"wake word name check weights missing: {wpath}")
    if _sha256(wpath) != meta.get("weights_sha256"):
        raise WakeNameCheckError(f"wake word name check weights {wpath} do not match the "
                                 f"sha256 in {mpath.name} (corrupt or replaced)")
    try:
        with np.load(wpath, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k], dtype=np.float32) for k in z.files}
        layers = tuple((arrays[f"w{i}"], arrays[f"b{i}"]) for i in range(int(meta["n_layers"])))
        mean, scale, threshold = arrays["mean"], arrays["scale"], float(meta["threshold"])
    except Exception as exc:  # numpy's zip/format errors, a missing key or number
        raise WakeNameCheckError(f"wake word name check {wpath}: unreadable or incomplete "
                                 f"({exc})") from None
    dim, ok = FEATURE_DIM, bool(layers)
    for w, b in layers:
        ok = ok and w.ndim == 2 and w.shape[0] == dim and b.shape == (w.shape[1],)
        dim = w.shape[1] if w.ndim == 2 else -1
    ok = ok and dim == 1 and mean.shape == (FEATURE_DIM,) and scale.shape == (FEATURE_DIM,)
    ok = ok and bool(np.all(scale > 0)) and all(np.all(np.isfinite(a)) for a in arrays.values())
    if not ok or not 0.0 < threshold < 1.0:
        raise WakeNameCheckError(f"wake word name check {mpath} is inconsistent (shapes, "
                                 "weights or threshold)")
    return WakeNameCheck(mean, scale, layers, threshold,
                         {k: v for k, v in meta.items() if k in ("training", "summary")})
