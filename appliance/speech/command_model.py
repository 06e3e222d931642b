"""The command model: a small head over the pretrained speech embedding that says which
whole phrase an utterance was ("robot, stop", "stop" without the wake word, "robot" alone,
"robot" + something that is no command, or none of these).

Why whole phrases and not words: the embedding sees about 0.8 s at a time, which covers
"robot stop" in one or two windows, so a classifier over the utterance's embedding sequence
learns the wake word and the command together, and learns to refuse "robot, what time is
it" from examples of exactly that (the grammar decoders mapped it to the nearest command).

Files (shipped in ``appliance/speech/data/command_model/``, made by ``make train-speech``):
- ``command_model.npz``: the weights (numpy arrays, no pickle);
- ``command_model.json``: format version, classes, canonical phrase per intent, thresholds,
  the sha256 of the npz, the front end's file hashes, and the training summary/manifest.
Inference is numpy only (two matrix products), so the Pi needs neither torch nor sklearn.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from appliance.speech.speech_embedding import EMBEDDING_DIM, EMBEDDING_SHA256, MEL_SHA256

FORMAT_VERSION = 2
SHIPPED_MODEL_DIR = Path(__file__).resolve().parent / "data" / "command_model"
WEIGHTS_NAME = "command_model.npz"
MANIFEST_NAME = "command_model.json"
N_SEGMENTS = 4
FEATURE_DIM = EMBEDDING_DIM * (N_SEGMENTS + 2) + 1
#: The wake word verifier reads only the first time segment and the length: whatever is said
#: after "robot" cannot make it hear "robot" (the phrase head alone heard "walk forward" as
#: "robot, walk forward" on voices it had not been trained on).
WAKE_FEATURES = np.r_[0:EMBEDDING_DIM, FEATURE_DIM - 1]

#: Classes other than ``wake:<intent>`` and ``bare:<intent>``.
NONE = "none"  # speech without the wake word that is no command, or not speech
WAKE_ONLY = "wake_only"  # "robot" alone: arms the gate for the next utterance
WAKE_OTHER = "wake_other"  # "robot" + words that are no command: refused


class CommandModelError(RuntimeError):
    """The model files are missing, corrupt or of another version: one line, no traceback."""


def pool_features(embeddings: np.ndarray) -> np.ndarray:
    """Embedding sequence (n, 96) -> one fixed-size vector.

    Four time segments' means keep the order ("robot stop" vs "stop robot"), the maximum
    and standard deviation keep short events, and log(n) the length. Written out here (and
    used by training) so the appliance and the trainer cannot differ.
    """
    e = np.asarray(embeddings, dtype=np.float32)
    if e.ndim != 2 or e.shape[1] != EMBEDDING_DIM:
        raise ValueError(f"embeddings must be (n, {EMBEDDING_DIM}), got {e.shape}")
    n = e.shape[0]
    if n == 0:
        return np.zeros(FEATURE_DIM, dtype=np.float32)
    parts = []
    for i in range(N_SEGMENTS):
        lo = (i * n) // N_SEGMENTS
        hi = max(((i + 1) * n) // N_SEGMENTS, lo + 1)
        lo = min(lo, n - 1)
        parts.append(e[lo:hi].mean(axis=0))
    parts.append(e.max(axis=0))
    parts.append(e.std(axis=0))
    parts.append(np.array([math.log(n)], dtype=np.float32))
    return np.concatenate(parts).astype(np.float32)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True)
class CommandModel:
    classes: tuple[str, ...]
    canonical: dict[str, str]  # intent -> phrase the NLU maps to it
    thresholds: dict[str, float]  # intent -> minimum probability of its wake class
    mean: np.ndarray
    scale: np.ndarray
    layers: tuple[tuple[np.ndarray, np.ndarray], ...]  # (W, b) per layer, ReLU between
    info: dict[str, Any]
    #: The wake word verifier: its own normalisation and layers over ``WAKE_FEATURES``, one
    #: output (logit of "the utterance starts with the wake word"), and its threshold.
    wake_mean: np.ndarray = field(default_factory=lambda: np.zeros(len(WAKE_FEATURES)))
    wake_scale: np.ndarray = field(default_factory=lambda: np.ones(len(WAKE_FEATURES)))
    wake_layers: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    wake_threshold: float = 0.5

    @property
    def intents(self) -> tuple[str, ...]:
        return tuple(c.split(":", 1)[1] for c in self.classes if c.startswith("wake:"))

    def wake_probability(self, features: np.ndarray) -> np.ndarray | float:
        """P(the utterance starts with the wake word), from the verifier alone."""
        x = ((np.atleast_2d(features).astype(np.float32)[:, WAKE_FEATURES] - self.wake_mean)
             / self.wake_scale)
        x = forward(x, self.wake_layers)
        p = 1.0 / (1.0 + np.exp(-np.clip(x[:, -1], -50.0, 50.0)))
        return float(p[0]) if np.ndim(features) == 1 else p

    def probabilities(self, features: np.ndarray) -> np.ndarray:
        """Class probabilities of pooled features (one vector or a batch)."""
        x = (np.atleast_2d(features).astype(np.float32) - self.mean) / self.scale
        x = forward(x, self.layers)
        x = x - x.max(axis=1, keepdims=True)
        p = np.exp(x)
        p /= p.sum(axis=1, keepdims=True)
        return p[0] if np.ndim(features) == 1 else p

    def save(self, directory: Path) -> Path:
        """Write weights and manifest; the manifest records the weights' sha256."""
        directory.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {"mean": self.mean, "scale": self.scale,
                                         "wake_mean": self.wake_mean,
                                         "wake_scale": self.wake_scale}
        for i, (w, b) in enumerate(self.layers):
            arrays[f"w{i}"] = w.astype(np.float32)
            arrays[f"b{i}"] = b.astype(np.float32)
        for i, (w, b) in enumerate(self.wake_layers):
            arrays[f"wake_w{i}"] = w.astype(np.float32)
            arrays[f"wake_b{i}"] = b.astype(np.float32)
        weights = directory / WEIGHTS_NAME
        np.savez(weights, **arrays)  # type: ignore[arg-type]
        manifest = {
            "format_version": FORMAT_VERSION,
            "classes": list(self.classes),
            "canonical": self.canonical,
            "thresholds": self.thresholds,
            "n_layers": len(self.layers),
            "n_wake_layers": len(self.wake_layers),
            "wake_threshold": self.wake_threshold,
            "feature_dim": FEATURE_DIM,
            "weights_sha256": _sha256(weights),
            "front_end": {"melspectrogram_sha256": MEL_SHA256,
                          "embedding_model_sha256": EMBEDDING_SHA256},
            **self.info,
        }
        path = directory / MANIFEST_NAME
        path.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
        return path


def read_manifest(path: Path, error: type[RuntimeError], what: str, maker: str) -> Any:
    """A model's JSON manifest; missing or unreadable is ``error``, naming the file and the
    command (``maker``) that builds it."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{what} manifest missing: {path} ({maker} builds it)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{what} manifest {path} unreadable: {exc}") from None


def read_weights(path: Path, sha256: object, manifest_name: str, error: type[RuntimeError],
                 what: str) -> dict[str, np.ndarray]:
    """A model's npz weights as float32 arrays, after checking them against the sha256 its
    manifest (``manifest_name``) records; missing, altered or unreadable is ``error``."""
    if not path.is_file():
        raise error(f"{what} weights missing: {path}")
    if _sha256(path) != sha256:
        raise error(f"{what} weights {path} do not match the sha256 in {manifest_name} "
                    "(corrupt or replaced)")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: np.asarray(z[k], dtype=np.float32) for k in z.files}
    except Exception as exc:  # numpy raises ValueError/OSError/zipfile errors
        raise error(f"{what} weights {path} unreadable: {exc}") from None


def load_command_model(directory: Path | None = None) -> CommandModel:
    """Load and validate; every failure is a ``CommandModelError`` naming the file."""
    d = directory or SHIPPED_MODEL_DIR
    mpath, wpath = d / MANIFEST_NAME, d / WEIGHTS_NAME
    meta = read_manifest(mpath, CommandModelError, "command model", "make train-speech")
    if not isinstance(meta, dict):
        raise CommandModelError(f"command model manifest {mpath} is not a JSON object")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CommandModelError(
            f"command model {mpath} has format version {meta.get('format_version')!r}; "
            f"this software reads version {FORMAT_VERSION}")
    front = meta.get("front_end") or {}
    if (front.get("melspectrogram_sha256") != MEL_SHA256
            or front.get("embedding_model_sha256") != EMBEDDING_SHA256):
        raise CommandModelError(f"command model {mpath} was trained on another front end")
    arrays = read_weights(wpath, meta.get("weights_sha256"), mpath.name, CommandModelError,
                          "command model")
    try:
        classes = tuple(str(c) for c in meta["classes"])
        canonical = {str(k): str(v) for k, v in meta["canonical"].items()}
        thresholds = {str(k): float(v) for k, v in meta["thresholds"].items()}
        n_layers = int(meta["n_layers"])
        layers = tuple((arrays[f"w{i}"], arrays[f"b{i}"]) for i in range(n_layers))
        mean, scale = arrays["mean"], arrays["scale"]
        n_wake = int(meta["n_wake_layers"])
        wake_layers = tuple((arrays[f"wake_w{i}"], arrays[f"wake_b{i}"])
                            for i in range(n_wake))
        wake_mean, wake_scale = arrays["wake_mean"], arrays["wake_scale"]
        wake_threshold = float(meta["wake_threshold"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CommandModelError(f"command model {mpath}: missing or malformed {exc}") from None
    intents = [c.split(":", 1)[1] for c in classes if c.startswith("wake:")]
    problems = []
    if mean.shape != (FEATURE_DIM,) or scale.shape != (FEATURE_DIM,) or np.any(scale <= 0):
        problems.append("normalisation arrays")
    dim = FEATURE_DIM
    for i, (w, b) in enumerate(layers):
        if w.ndim != 2 or w.shape[0] != dim or b.shape != (w.shape[1],):
            problems.append(f"layer {i} shape")
            break
        dim = w.shape[1]
    if dim != len(classes):
        problems.append("output size vs classes")
    dim = len(WAKE_FEATURES)
    for i, (w, b) in enumerate(wake_layers):
        if w.ndim != 2 or w.shape[0] != dim or b.shape != (w.shape[1],):
            problems.append(f"wake layer {i} shape")
            break
        dim = w.shape[1]
    if not wake_layers or dim != 1 or wake_mean.shape != (len(WAKE_FEATURES),) or \
            wake_scale.shape != (len(WAKE_FEATURES),) or np.any(wake_scale <= 0):
        problems.append("wake word verifier")
    if not 0.0 < wake_threshold < 1.0:
        problems.append("wake threshold outside (0, 1)")
    if {NONE, WAKE_ONLY, WAKE_OTHER} - set(classes) or not intents:
        problems.append("classes")
    if set(canonical) != set(intents) or set(thresholds) != set(intents):
        problems.append("canonical phrases / thresholds per intent")
    if any(not (0.0 < t <= 1.0) for t in thresholds.values()):
        problems.append("thresholds outside (0, 1]")
    if not all(np.all(np.isfinite(a)) for a in arrays.values()):
        problems.append("non-finite weights")
    if problems:
        raise CommandModelError(f"command model {mpath} is inconsistent: {', '.join(problems)}")
    info = {k: v for k, v in meta.items() if k in ("training", "trained_at", "summary")}
    return CommandModel(classes, canonical, thresholds, mean, scale, layers, info,
                        wake_mean, wake_scale, wake_layers, wake_threshold)


def forward(x: np.ndarray, layers: tuple[tuple[np.ndarray, np.ndarray], ...]) -> np.ndarray:
    """A small network of (W, b) layers, ReLU between: the heads share it (numpy only)."""
    for i, (w, b) in enumerate(layers):
        x = x @ w + b
        if i < len(layers) - 1:
            x = np.maximum(x, 0.0)
    return x
