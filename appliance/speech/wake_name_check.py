"""Was it the wake word, or a name like it? A second opinion from Whisper's own encoder.

Whisper is prompted with the wake word ("Robot, X."), so it writes "Rob, walk forward" as
"Robot, walk forward.": the name was said, the wake word has its time in the audio and the
command words their support. The names weighed against it without the prompt
(``engine_whisper.WAKE_RIVALS``) catch most but not all: "Rob" is the first sound of
"robot", and the decoder's first-token margin is within a few log p either way.

This check reads the encoder states around where the unprompted alignment ends the wake word:
``HALF_FRAMES`` either side, as ``N_SEGMENTS`` means of ``SEGMENT_FRAMES`` (20 ms each). There
"robot, w-" and "Rob, w-" differ (a syllable more, no pause), and the states already exist:
the check costs one small network per command, no second model. A head trained on synthetic
speech tells "robot, ..." from "<a name like it>, ...", "<another word>, ..." and the command
alone, each aligned as if Whisper had written "Robot, ..." (``make wake-name-check``,
``appliance.speech.training.wake_names``), the way openWakeWord trains a detector on
synthetic negatives that sound like its phrase.

Tried first on the openWakeWord speech embedding (the ``embedding`` engine's front end) over
the utterance's first 1.2 s: it hears a said "robot" in noise too weakly (docs/speech.md,
"A name like the wake word, by sound").

Files (``appliance/speech/data/wake_name_check/``): ``wake_name_check.npz`` (weights, no
pickle) and ``wake_name_check.json`` (format version, threshold, the weights' sha256, the
Whisper weights it reads the states of, the training summary). Inference is numpy.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from appliance.speech.command_model import forward, read_manifest, read_weights

FORMAT_VERSION = 1
SHIPPED_DIR = Path(__file__).resolve().parent / "data" / "wake_name_check"
WEIGHTS_NAME = "wake_name_check.npz"
MANIFEST_NAME = "wake_name_check.json"
HALF_FRAMES = 30  # 0.6 s either side of the wake word's end
SEGMENT_FRAMES = 10
N_SEGMENTS = 2 * HALF_FRAMES // SEGMENT_FRAMES
STATE_DIM = 384  # Whisper tiny's encoder width
FEATURE_DIM = N_SEGMENTS * STATE_DIM


class WakeNameCheckError(RuntimeError):
    """The check's files are missing, corrupt, of another version or for other Whisper
    weights: one line."""


class OtherWhisperWeights(WakeNameCheckError):
    """A sound check trained on the states of other Whisper weights (the float model
    configured, say): it cannot read these, and is left out like the voice bank."""


def first_word_frames(unprompted: Sequence[tuple[str, float]], frames: Sequence[int]
                      ) -> tuple[str, int] | None:
    """The first word of an unprompted alignment and its encoder frames: its letter tokens up
    to a space or punctuation, as ``engine_whisper`` reads it (the path starts at frame 0, so
    the count is where the word ends). None when the alignment was not measured or has no
    word."""
    if not unprompted or len(unprompted) != len(frames):
        return None
    word, n = "", 0
    for (token, _), k in zip(unprompted, frames, strict=True):
        letters = token.strip()
        if not letters.isalpha():
            if word:
                break
            continue  # the engine's reading too: only letters count
        if word and token.startswith(" "):
            break
        word += letters.lower()
        n += k
    return (word, n) if word else None


def junction_features(states: np.ndarray, end_frame: int) -> np.ndarray:
    """The states ``HALF_FRAMES`` either side of ``end_frame`` (zeros beyond the audio), as
    ``N_SEGMENTS`` means in order."""
    s = np.asarray(states, dtype=np.float32)
    if s.ndim != 2 or s.shape[1] != STATE_DIM:
        raise ValueError(f"states must be (n, {STATE_DIM}), got {s.shape}")
    window = np.zeros((2 * HALF_FRAMES, STATE_DIM), dtype=np.float32)
    lo = int(end_frame) - HALF_FRAMES
    part = s[max(0, lo) : max(0, int(end_frame) + HALF_FRAMES)]
    start = max(0, -lo)
    window[start : start + len(part)] = part[: 2 * HALF_FRAMES - start]
    return window.reshape(N_SEGMENTS, SEGMENT_FRAMES, STATE_DIM).mean(axis=1).reshape(-1)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True)
class WakeNameCheck:
    mean: np.ndarray
    scale: np.ndarray
    layers: tuple[tuple[np.ndarray, np.ndarray], ...]  # (W, b), ReLU between; one output
    threshold: float  # P(the wake word) under this: a name or another word
    whisper_weights_sha256: str  # the states it was trained on come from these weights
    info: dict[str, Any] = field(default_factory=dict)

    def probability(self, features: np.ndarray) -> np.ndarray | float:
        """P(the wake word was said) of one feature vector or a batch."""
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
                    "window": {"half_frames": HALF_FRAMES, "segment_frames": SEGMENT_FRAMES},
                    "weights_sha256": _sha256(weights),
                    "whisper_weights_sha256": self.whisper_weights_sha256, **self.info}
        path = directory / MANIFEST_NAME
        path.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
        return path


def load_wake_name_check(whisper_weights_sha256: str, directory: Path | None = None
                         ) -> WakeNameCheck:
    """Load and validate for the Whisper weights that run; every failure is a
    ``WakeNameCheckError`` naming the file."""
    d = directory or SHIPPED_DIR
    mpath, wpath = d / MANIFEST_NAME, d / WEIGHTS_NAME
    meta = read_manifest(mpath, WakeNameCheckError, "wake word name check",
                         "make wake-name-check")
    if not isinstance(meta, dict) or meta.get("format_version") != FORMAT_VERSION:
        raise WakeNameCheckError(f"wake word name check {mpath} is not format version "
                                 f"{FORMAT_VERSION}")
    if meta.get("window") != {"half_frames": HALF_FRAMES, "segment_frames": SEGMENT_FRAMES} \
            or meta.get("feature_dim") != FEATURE_DIM:
        raise WakeNameCheckError(f"wake word name check {mpath} was trained on another "
                                 "window of the states")
    if meta.get("whisper_weights_sha256") != whisper_weights_sha256:
        raise OtherWhisperWeights(f"wake word name check {mpath} was trained on the states of "
                                  "other Whisper weights than the ones loaded")
    arrays = read_weights(wpath, meta.get("weights_sha256"), mpath.name, WakeNameCheckError,
                          "wake word name check")
    try:
        layers = tuple((arrays[f"w{i}"], arrays[f"b{i}"]) for i in range(int(meta["n_layers"])))
        mean, scale, threshold = arrays["mean"], arrays["scale"], float(meta["threshold"])
    except (KeyError, TypeError, ValueError) as exc:  # a missing array or number
        raise WakeNameCheckError(f"wake word name check {wpath}: incomplete ({exc})") from None
    dim, ok = FEATURE_DIM, bool(layers)
    for w, b in layers:
        ok = ok and w.ndim == 2 and w.shape[0] == dim and b.shape == (w.shape[1],)
        dim = w.shape[1] if w.ndim == 2 else -1
    ok = ok and dim == 1 and mean.shape == (FEATURE_DIM,) and scale.shape == (FEATURE_DIM,)
    ok = ok and bool(np.all(scale > 0)) and all(np.all(np.isfinite(a)) for a in arrays.values())
    if not ok or not 0.0 < threshold < 1.0:
        raise WakeNameCheckError(f"wake word name check {mpath} is inconsistent (shapes, "
                                 "weights or threshold)")
    return WakeNameCheck(mean, scale, layers, threshold, whisper_weights_sha256,
                         {k: v for k, v in meta.items() if k in ("training", "summary")})
