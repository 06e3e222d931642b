"""Adapting the embedding engine's command model to one wearer, from enrollment takes.

What is fitted: the generic phrase head and wake word verifier, fine-tuned (same shapes,
same normalisation, same classes) on the wearer's takes *and* the anchor bank of the 53
training voices (``training.anchor_bank``), with a pull towards the generic weights. The
wearer's takes carry most of the weight, so the networks learn how this person says each
command; the bank keeps every class populated with what the wearer did not say, so the head
does not start to fire on it. Each take is used as recorded and six more times: in the
wearer's own background (from the enrollment's quiet recording) at 15, 8 and 3 dB SNR, 12 %
slower and faster, and once with the training augmentation's noises, at other levels.

Why fine-tuning in numpy: tried first, a new linear head over the same features (softmax
regression) heard the wearer's held-back takes worse than the generic model did (3 of 7 vs 5
of 7 on SVOX Pico en-GB) and its probabilities were too flat for the generic thresholds;
starting from the generic networks keeps what they know. The Pi runs the fit without torch
or scikit-learn. Why not PocketSphinx MLLR: the pocketsphinx wheel's en-us model is the
semi-continuous "ptm" build without ``mixture_weights``, which sphinxtrain's ``bw`` needs to
collect adaptation statistics, and no full model can be downloaded here; and PocketSphinx is
not the engine that would then run (docs/wearers.md).

Thresholds: the generic model's per-intent thresholds are kept or raised, never lowered:
after the fit, the bank's threshold voices (a fifth of the bank's voices, never fitted) and
the wearer's own negatives may fire a motion command at most 0.2 % of the time and stop at
most 1 %, as for the generic model. So a profile cannot make a command easier to trigger
falsely than the budget the generic model was held to.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from appliance.speech.capture import to_pcm16
from appliance.speech.command_model import (
    FEATURE_DIM,
    NONE,
    WAKE_FEATURES,
    CommandModel,
    pool_features,
)
from appliance.speech.speech_embedding import FrontEndModels, embed_audio
from appliance.speech.training import augment
from appliance.speech.training.anchor_bank import AnchorBank

log = logging.getLogger(__name__)

SAMPLE_RATE_HZ = 16000
#: Weight of one wearer clip against one bank clip of the same class (after balancing).
WEARER_WEIGHT = 20.0
BACKGROUND_SNRS_DB = (15.0, 8.0, 3.0)
SPEED_FACTORS = (0.88, 1.12)
FINETUNE_STEPS = 200
#: Every second clip of the fitted bank voices: half the fit's time (the Pi's 2 minutes), and
#: on two held-out voices the same or one more command heard than with all of them.
BANK_FIT_EVERY = 2
THRESHOLD_VOICE_EVERY = 5  # every 5th bank voice chooses thresholds and is never fitted
MOTION_MAX_FA = 0.002
STOP_MAX_FA = 0.01
WAKE_MAX_FA = 0.05
PREROLL_S = 0.3  # what the endpointer keeps before speech
TAIL_S = 0.4  # and after it (its hangover)


@dataclass(frozen=True)
class Take:
    """One enrollment recording and what it is: a class of the command model."""

    key: str
    label: str  # "wake:stand", "wake_other", "wake_only", "bare:walk", "none"
    samples: np.ndarray  # int16, 16 kHz mono


@dataclass(frozen=True)
class Adapted:
    model: CommandModel
    report: dict


def speech_span(samples: np.ndarray) -> tuple[int, int] | None:
    """First and last sample of the 10 ms frames within 35 dB of the loudest, or None."""
    n = len(samples) // 160
    if n == 0:
        return None
    frames = samples[: n * 160].astype(np.float64).reshape(n, 160)
    p = np.mean(frames**2, axis=1) + 1e-3
    loud = np.flatnonzero(p > p.max() * 10 ** (-35 / 10))
    if loud.size == 0:
        return None
    return int(loud[0]) * 160, int(loud[-1] + 1) * 160


def trim_take(samples: np.ndarray) -> np.ndarray:
    """The take as the endpointer would hand it over: speech with 0.3 s before, 0.4 s after."""
    span = speech_span(samples)
    if span is None:
        return samples
    lo = max(0, span[0] - int(PREROLL_S * SAMPLE_RATE_HZ))
    hi = min(len(samples), span[1] + int(TAIL_S * SAMPLE_RATE_HZ))
    return samples[lo:hi]


def _mix(speech: np.ndarray, noise: np.ndarray, snr_db: float, rng: np.random.Generator
         ) -> np.ndarray:
    x = speech.astype(np.float64)
    start = int(rng.integers(0, max(1, len(noise) - len(x))))
    n = np.resize(noise[start:], len(x)).astype(np.float64)
    n -= n.mean()
    n /= np.sqrt(np.mean(n**2)) + 1e-9
    x = x + n * np.sqrt(augment.active_power(x) / 10 ** (snr_db / 10.0))
    peak = np.abs(x).max()
    x *= 32767.0 * 10 ** (float(rng.uniform(-18.0, -3.0)) / 20.0) / (peak + 1e-9)
    return to_pcm16(x)


def _resample(x: np.ndarray, factor: float) -> np.ndarray:
    n = int(len(x) / factor)
    return np.interp(np.arange(n) * factor, np.arange(len(x)), x.astype(np.float64)
                     ).astype(np.int16)


def take_variants(samples: np.ndarray, background: np.ndarray | None,
                  rng: np.random.Generator) -> list[np.ndarray]:
    """The trimmed take, and the same in the wearer's background and the training noises.

    Also tried: each noisy copy once more through the pipeline's RNNoise (in noise the
    recogniser hears the denoised signal). It heard one more clean command of 27 on Flite
    awb and one more of 7 at fan 5 dB on Pico en-GB, but fired on two more "robot + other"
    near misses of 10 there, and tripled the adaptation's CPU time (RNNoise frame by
    frame in Python: 17 -> 55-64 s here, past the Pi's two minutes), so it is not in."""
    base = trim_take(samples)
    out = [base]
    quiet = background is None or len(background) < SAMPLE_RATE_HZ // 2 \
        or float(np.std(background)) < 1.0
    for snr in BACKGROUND_SNRS_DB:
        if quiet:
            aug = augment.draw(rng, noisy=True)
            out.append(augment.apply(base, dataclasses.replace(aug, snr_db=snr, lead_s=0.0,
                                                               tail_s=0.0, noise="coloured"),
                                     rng, None))
        else:
            assert background is not None
            out.append(_mix(base, background, snr, rng))
    # Slower and faster (resampled: rate and pitch together): a wearer says a command at
    # another pace each time, and three takes cannot show every pace (+5 of 27 clean
    # commands heard on Flite awb, none lost on Pico en-GB).
    out += [_resample(base, f) for f in SPEED_FACTORS]
    aug = augment.draw(rng, noisy=True)
    out.append(augment.apply(base, dataclasses.replace(aug, lead_s=0.0, tail_s=0.0,
                                                       noise=("coloured", "machine")[
                                                           int(rng.integers(0, 2))]),
                             rng, None))
    return out


def background_clips(background: np.ndarray, rng: np.random.Generator, n: int = 8
                     ) -> list[np.ndarray]:
    """Slices of the wearer's background, as the none class (what the room sounds like)."""
    if len(background) < SAMPLE_RATE_HZ:
        return []
    out = []
    for _ in range(n):
        length = int(rng.uniform(0.8, 2.0) * SAMPLE_RATE_HZ)
        length = min(length, len(background))
        start = int(rng.integers(0, len(background) - length + 1))
        out.append(background[start : start + length])
    return out


def take_features(models: FrontEndModels, clips: Sequence[np.ndarray]) -> np.ndarray:
    return np.stack([pool_features(embed_audio(models, c)) for c in clips]) if clips \
        else np.zeros((0, FEATURE_DIM), np.float32)


def _finetune(layers: tuple[tuple[np.ndarray, np.ndarray], ...], x: np.ndarray,
              y: np.ndarray, w: np.ndarray, *, binary: bool, steps: int = FINETUNE_STEPS,
              lr: float = 3e-3, pull: float = 1e-3
              ) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Fine-tune a ReLU network (the generic model's) on weighted examples: full batch, Adam,
    an L2 pull towards the starting weights so what the generic model knows about everything
    the wearer did not say stays. Deterministic (no sampling). ``binary``: one output logit
    (the wake word verifier), else softmax over the classes."""
    # float32 throughout: half the time of float64 on the Pi, and the fit does not need more.
    x = x.astype(np.float32)
    w = w.astype(np.float32)
    params = [p.astype(np.float32).copy() for wb in layers for p in wb]
    start = [p.copy() for p in params]
    m: list[np.ndarray] = [np.zeros_like(p) for p in params]
    v: list[np.ndarray] = [np.zeros_like(p) for p in params]
    wn = (w / w.sum())[:, None]
    n_out = params[-1].shape[0]
    target = y[:, None].astype(np.float32) if binary else np.eye(n_out, dtype=np.float32)[y]
    b1, b2 = 0.9, 0.999
    for t in range(1, steps + 1):
        acts = [x]
        for i in range(0, len(params), 2):
            z = acts[-1] @ params[i] + params[i + 1]
            acts.append(np.maximum(z, 0.0) if i < len(params) - 2 else z)
        z = acts[-1]
        if binary:
            p = 1.0 / (1.0 + np.exp(-np.clip(z, -50, 50)))
        else:
            z = z - z.max(axis=1, keepdims=True)
            p = np.exp(z)
            p /= p.sum(axis=1, keepdims=True)
        delta = (p - target) * wn
        grads: list[np.ndarray] = [np.zeros(0)] * len(params)
        for i in range(len(params) - 2, -1, -2):
            a = acts[i // 2]
            grads[i] = a.T @ delta + 2 * pull * (params[i] - start[i])
            grads[i + 1] = delta.sum(axis=0)
            if i > 0:
                delta = (delta @ params[i].T) * (acts[i // 2] > 0)
        for i, g in enumerate(grads):
            m[i] = b1 * m[i] + (1 - b1) * g
            v[i] = b2 * v[i] + (1 - b2) * g**2
            params[i] -= lr * (m[i] / (1 - b1**t)) / (np.sqrt(v[i] / (1 - b2**t)) + 1e-8)
    return tuple((params[i].astype(np.float32), params[i + 1].astype(np.float32))
                 for i in range(0, len(params), 2))


def _class_weights(labels: Sequence[str], classes: Sequence[str]) -> np.ndarray:
    counts = {c: 0 for c in classes}
    for lab in labels:
        counts[lab] += 1
    return np.array([1.0 / max(counts[lab], 1) for lab in labels])


def fit_wearer_model(generic: CommandModel, bank: AnchorBank, wearer_x: np.ndarray,
                     wearer_labels: Sequence[str], *, wearer: str = "") -> Adapted:
    """The adapted model and what its thresholds were chosen on."""
    classes = list(generic.classes)
    unknown = sorted(set(wearer_labels) - set(classes))
    if unknown:
        raise ValueError(f"takes of unknown classes: {unknown}")
    threshold_voice = bank.voices % THRESHOLD_VOICE_EVERY == THRESHOLD_VOICE_EVERY - 1
    fit_idx = np.flatnonzero(~threshold_voice)[::BANK_FIT_EVERY]
    bank_labels = [bank.labels[i] for i in fit_idx]
    x = np.concatenate([bank.features[fit_idx], wearer_x]).astype(np.float64)
    labels = [*bank_labels, *wearer_labels]
    # Each class of the bank weighs 1 in all, each class of the wearer's takes WEARER_WEIGHT.
    weights = np.concatenate([_class_weights(bank_labels, classes),
                              _class_weights(wearer_labels, classes) * WEARER_WEIGHT])
    y = np.array([classes.index(lab) for lab in labels])
    # Fine-tune the generic networks, in the generic model's own normalisation.
    head = _finetune(generic.layers, (x - generic.mean) / generic.scale, y, weights,
                     binary=False)
    yw = np.array([lab.startswith("wake") for lab in labels], dtype=int)
    wbin = np.where(yw == 1, 1.0 / max(yw.sum(), 1), 1.0 / max((1 - yw).sum(), 1))
    wbin *= np.where(np.arange(len(labels)) >= len(bank_labels), WEARER_WEIGHT, 1.0)
    wake_layers = _finetune(generic.wake_layers,
                            (x[:, WAKE_FEATURES] - generic.wake_mean) / generic.wake_scale,
                            yw, wbin, binary=True)
    draft = dataclasses.replace(generic, layers=head, wake_layers=wake_layers, info={})

    # Thresholds on what was not fitted (the bank's threshold voices) and the wearer's own
    # negatives: raised until the budget holds, never below the generic model's.
    tx = np.concatenate([bank.features[threshold_voice], wearer_x])
    tl = [bank.labels[i] for i in np.flatnonzero(threshold_voice)] + list(wearer_labels)
    no_wake = np.array([not lab.startswith("wake") for lab in tl])
    pw = np.asarray(draft.wake_probability(tx))
    wake_threshold = generic.wake_threshold
    for t in np.round(np.arange(generic.wake_threshold, 0.991, 0.01), 2):
        wake_threshold = float(t)
        if (pw[no_wake] >= t).mean() <= WAKE_MAX_FA:
            break
    draft = dataclasses.replace(draft, wake_threshold=wake_threshold)
    p = draft.probabilities(tx)
    top = p.argmax(axis=1)
    verified = pw >= wake_threshold
    negative = np.array([not lab.startswith("wake:") for lab in tl])
    thresholds: dict[str, float] = {}
    chosen_on: dict[str, dict[str, float]] = {}
    for intent, generic_t in generic.thresholds.items():
        k = classes.index(f"wake:{intent}")
        budget = STOP_MAX_FA if intent == "stop" else MOTION_MAX_FA
        chosen = 0.99
        for t in np.round(np.arange(generic_t, 0.991, 0.01), 2):
            if ((top == k) & (p[:, k] >= t) & verified)[negative].mean() <= budget:
                chosen = float(t)
                break
        thresholds[intent] = max(chosen, generic_t)
        fires = (top == k) & (p[:, k] >= thresholds[intent]) & verified
        chosen_on[intent] = {"threshold": thresholds[intent], "generic": generic_t,
                             "false_accepts": round(float(fires[negative].mean()), 5)}
    info = {"training": {**generic.info.get("training", {}), "adapted_for": wearer,
                         "wearer_clips": len(wearer_labels),
                         "bank_clips_fitted": len(bank_labels)},
            "summary": {"thresholds_on": chosen_on, "wake_threshold": wake_threshold,
                        "threshold_clips": len(tl)}}
    model = dataclasses.replace(draft, thresholds=thresholds, info=info)
    return Adapted(model, {"thresholds": chosen_on, "wake_threshold": wake_threshold})


def classify(model: CommandModel, features: np.ndarray) -> list[str]:
    """What the engine would report per clip: ``wake:<intent>`` only above its threshold and
    with the verifier agreeing; otherwise the class, or ``none`` for a weak command."""
    p = model.probabilities(features)
    pw = np.atleast_1d(np.asarray(model.wake_probability(features)))
    out = []
    for row, wake_p in zip(p, pw, strict=True):
        label = model.classes[int(row.argmax())]
        if label.startswith("wake:"):
            intent = label.split(":", 1)[1]
            if row.max() < model.thresholds[intent]:
                label = NONE
            elif wake_p < model.wake_threshold:
                label = f"bare:{intent}"
        out.append(label)
    return out
