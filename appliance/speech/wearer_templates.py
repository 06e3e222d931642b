"""A wearer's own takes as templates: the whisper engine's second opinion for that wearer.

Why templates and not a fine-tune: Whisper's decoder cannot be retrained on a Pi in
minutes, and the wearer gives only three takes per command. What the takes can do is say
what *this* voice sounds like saying each command. Each enrollment take is kept as the
sequence of Whisper's own encoder states (384 numbers per 20 ms, the same states the
decoder reads), and an utterance Whisper could not read as a command is compared with
every take by dynamic time warping. The encoder was trained on 680 000 hours of real,
noisy speech, so its states of "robot, sit" in a fan are still close to the wearer's quiet
take: on the tune voices this took fan 5 dB from 23.8 % to 9.5 % IER (docs/wearers.md).

The templates only ever *rescue* an utterance Whisper left without a command; they never
override a command Whisper heard. Over a text Whisper was sure of they speak only after the
wake word and under a stricter rule (``WEARER_SURE_RULE``): "robot, what time is it" written
at mean log p -0.1 stays a non-command unless the audio is far nearer a command take than
every negative one. The wearer's own negative takes ("robot, how are you today") are templates of
"no command": a command must be nearer than every one of them by a margin.

The file is tied to the Whisper weights that made it (the encoder states of another model
mean nothing): a profile made with other weights is refused and the generic engine runs.
"""

from __future__ import annotations

import dataclasses
import io
import logging
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

TEMPLATES_FILE = "whisper_templates.npz"
#: 2: the takes' frames concatenated (``frames`` + ``lengths``); 1 (still read): padded.
TEMPLATES_FORMAT = 2
MATCH_CHUNK = 32  # templates per DTW call: bounds the temporaries to a few MB
NONE_LABEL = "none"
MIN_FRAMES = 5  # 100 ms of encoder states: shorter is no word
MAX_FRAMES = 400  # 8 s, the engine's utterance cap
# A rescue needs all three: the nearest take of a command at most MAX_DISTANCE away
# (normalised DTW cost, 1 - cosine per frame pair), the nearest take of any *other* command
# MIN_MARGIN farther, and the nearest negative take MIN_NEGATIVE_MARGIN farther. Chosen on
# the tune voices (docs/wearers.md) as the most rescues that fired on no more of 420
# non-commands after the wake word than Whisper alone (24), with one step of slack: margins
# of 0.02 or 0.05 fired on 26 and 24.
MAX_DISTANCE = 0.35
MIN_MARGIN = 0.03
MIN_NEGATIVE_MARGIN = 0.07


class TemplatesError(RuntimeError):
    """The templates file cannot be used: one line naming the reason."""


class OtherWeightsError(TemplatesError):
    """The file is sound but was made with other Whisper weights than the running ones."""


@dataclasses.dataclass(frozen=True)
class MatchRule:
    """When a match is clear enough to act on: the nearest command take at most
    ``max_distance`` away, the nearest take of another command ``min_margin`` farther, the
    nearest negative take ``min_negative_margin`` farther."""

    max_distance: float
    min_margin: float
    min_negative_margin: float


WEARER_RULE = MatchRule(MAX_DISTANCE, MIN_MARGIN, MIN_NEGATIVE_MARGIN)
#: Over a text Whisper was *sure* of that has the wake word but no command ("robot, go to
#: change." for "robot keep moving"): the nearest negative take must be much farther, since
#: the real near misses are sure texts. Chosen on the tune voices as wearers (their own takes,
#: then the voice bank; offline from one cached run, docs/wearers.md): negative margins of
#: 0.12-0.15 rescued one more clean command and fired on nothing more; 0.10-0.11 fired on 2-3
#: of 420 non-commands more ("robot, keep quiet"), 0.18 and over rescued nothing. 0.15, the
#: middle; no rescue was farther than 0.25, so the distance is held to 0.3.
WEARER_SURE_RULE = MatchRule(0.3, MIN_MARGIN, 0.15)


@dataclasses.dataclass(frozen=True)
class TemplateMatch:
    intent: str
    phrase: str  # what the nearest take said ("robot, stand up")
    distance: float
    margin: float  # to the nearest take of another command
    negative_margin: float  # to the nearest negative take (inf without negatives)

    def accepted_by(self, rule: MatchRule) -> bool:
        return (self.distance <= rule.max_distance and self.margin >= rule.min_margin
                and self.negative_margin >= rule.min_negative_margin)

    @property
    def accepted(self) -> bool:
        """By the wearer's rule."""
        return self.accepted_by(WEARER_RULE)


def pool_frames(x: np.ndarray, step: int) -> np.ndarray:
    """The mean of every ``step`` consecutive frames (a trailing odd frame dropped): a bank
    stored at 40 ms instead of 20 ms is half the size and a quarter of the DTW work."""
    if step == 1:
        return np.asarray(x, dtype=np.float32)
    n = len(x) // step * step
    return np.asarray(x[:n], dtype=np.float32).reshape(n // step, step, -1).mean(axis=1)


def _unit_rows(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    return x / (np.linalg.norm(x, axis=-1, keepdims=True) + 1e-6)


def dtw_costs(query: np.ndarray, bank: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Normalised symmetric DTW cost of ``query`` (n, d) against every template of ``bank``
    (K, m, d; row-normalised, zero-padded to m) whose true lengths are ``lengths``.

    Steps (1,1), (1,2), (2,1), so one sequence is at most twice as fast as the other (a
    sentence twice a command's length finds no path: cost inf). Written here rather than
    taken from librosa: 20 lines of numpy, vectorised over templates and columns (one numpy
    step per query frame), against a dependency on numba for the Pi."""
    q = _unit_rows(query)
    n = len(q)
    k, m, _ = bank.shape
    cost = 1.0 - np.einsum("nd,kmd->knm", q, bank.astype(np.float32))
    inf = np.float32(np.inf)
    acc = np.full((k, n + 2, m + 2), inf, np.float32)  # acc[:, i+2, j+2]: cell (i, j)
    acc[:, 2, 2] = 2 * cost[:, 0, 0]
    pad = np.full((k, 1), inf, np.float32)
    for i in range(1, n):
        ci = cost[:, i, :]
        diagonal = acc[:, i + 1, 1 : m + 1] + 2 * ci
        wide = acc[:, i + 1, 0:m] + 2 * np.concatenate([pad, cost[:, i, :-1]], 1) + ci
        tall = acc[:, i, 1 : m + 1] + 2 * cost[:, i - 1, :] + ci
        acc[:, i + 2, 2:] = np.minimum(diagonal, np.minimum(wide, tall))
    end = acc[np.arange(k), n + 1, lengths + 1]
    return np.asarray(end / (n + lengths), dtype=np.float64)


def _stored_takes(z: Any, fmt: int) -> list[np.ndarray] | None:
    """The takes of an open npz file of either format; None when the arrays do not fit."""
    lengths = z["lengths"]
    if lengths.ndim != 1 or len(lengths) == 0 or lengths.min() < 0:
        return None
    if fmt == 1:
        bank = z["bank"]
        if bank.ndim != 3 or len(bank) != len(lengths) or lengths.max() > bank.shape[1]:
            return None
        return [bank[i, : int(n)] for i, n in enumerate(lengths)]
    frames = z["frames"]
    ends = np.cumsum(lengths)
    if frames.ndim != 2 or int(ends[-1]) != len(frames):
        return None
    return list(np.split(frames, ends[:-1]))


class WearerTemplates:
    """Takes as encoder-state sequences, with the intent each one said (``"none"`` for the
    negatives): a wearer's (a profile), or other voices' (``voice_bank``).

    ``frame_step``: the takes are stored pooled over this many encoder frames (1: 20 ms as
    Whisper makes them), and a query is pooled the same way before it is matched."""

    def __init__(self, takes: Sequence[np.ndarray], labels: Sequence[str],
                 phrases: Sequence[str], weights_sha256: str, frame_step: int = 1) -> None:
        if frame_step not in (1, 2, 3, 4):
            raise TemplatesError(f"templates: frame step {frame_step} is not 1 .. 4")
        self.frame_step = frame_step
        if not takes or not (len(takes) == len(labels) == len(phrases)):
            raise TemplatesError("templates: no takes, or takes, labels and phrases differ "
                                 "in number")
        dims = {np.asarray(t).shape[-1] for t in takes}
        if len(dims) != 1 or any(np.asarray(t).ndim != 2 for t in takes):
            raise TemplatesError("templates: takes are not (frames, dim) arrays of one dim")
        self.lengths = np.array([len(t) for t in takes], dtype=np.int64)
        if self.lengths.min() < MIN_FRAMES or self.lengths.max() > MAX_FRAMES:
            raise TemplatesError(f"templates: a take is shorter than {MIN_FRAMES} or longer "
                                 f"than {MAX_FRAMES} frames")
        bank = np.zeros((len(takes), int(self.lengths.max()), dims.pop()), np.float16)
        for i, t in enumerate(takes):
            arr = np.asarray(t, dtype=np.float32)
            if not np.isfinite(arr).all():
                raise TemplatesError("templates: a take has values that are not finite")
            bank[i, : len(arr)] = _unit_rows(arr)
        self.bank = bank
        self.labels = tuple(labels)
        self.phrases = tuple(phrases)
        self.weights_sha256 = weights_sha256
        self._commands = sorted({lab for lab in self.labels if lab != NONE_LABEL})
        self._by_length = np.argsort(self.lengths, kind="stable")
        as_array = np.array(self.labels)
        self._takes_of = {lab: np.flatnonzero(as_array == lab) for lab in set(self.labels)}

    @property
    def intents(self) -> list[str]:
        return list(self._commands)

    def match(self, encoded: np.ndarray) -> TemplateMatch | None:
        """The nearest command take and its margins; None for too short an utterance or
        a bank with fewer than two commands (no margin can be measured)."""
        q = np.asarray(encoded, dtype=np.float32)
        if q.ndim != 2 or q.shape[1] != self.bank.shape[2] or len(self._commands) < 2:
            return None
        q = pool_frames(q[: MAX_FRAMES * self.frame_step], self.frame_step)
        if len(q) < MIN_FRAMES:
            return None
        costs = self._costs(q)
        best = {lab: int(idx[np.argmin(costs[idx])]) for lab, idx in self._takes_of.items()}
        ranked = sorted(self._commands, key=lambda lab: costs[best[lab]])
        first, second = best[ranked[0]], best[ranked[1]]
        negative = float(costs[best[NONE_LABEL]]) if NONE_LABEL in best else np.inf
        d = float(costs[first])
        return TemplateMatch(ranked[0], self.phrases[first], d, float(costs[second]) - d,
                             negative - d)

    def _costs(self, q: np.ndarray) -> np.ndarray:
        """DTW cost to every take, in chunks of similar length (little padding, bounded
        memory); a take more than twice as long or short as the query has no path (inf)
        and is not computed."""
        n = len(q)
        costs = np.full(len(self.lengths), np.inf)
        order = self._by_length
        lengths = self.lengths[order]
        order = order[(lengths < 2 * n) & (n < 2 * lengths)]
        for start in range(0, len(order), MATCH_CHUNK):
            idx = order[start : start + MATCH_CHUNK]
            m = int(self.lengths[idx].max())
            costs[idx] = dtw_costs(q, self.bank[idx, :m], self.lengths[idx])
        return costs

    def save(self, path: Path) -> None:
        buf = io.BytesIO()
        frames = np.concatenate([self.bank[i, : int(n)] for i, n in enumerate(self.lengths)])
        np.savez(buf, format=np.array(TEMPLATES_FORMAT), frames=frames, lengths=self.lengths,
                 labels=np.array(self.labels), phrases=np.array(self.phrases),
                 weights_sha256=np.array(self.weights_sha256),
                 frame_step=np.array(self.frame_step))
        path.write_bytes(buf.getvalue())

    @classmethod
    def load(cls, path: Path, weights_sha256: str, intents: Iterable[str]) -> WearerTemplates:
        """Checked: format, shapes, labels that are intents of the vocabulary, and the
        Whisper weights they were made with."""
        try:
            with np.load(path, allow_pickle=False) as z:
                fmt = int(z["format"])
                takes = _stored_takes(z, fmt) if fmt in (1, TEMPLATES_FORMAT) else None
                labels = [str(x) for x in z["labels"]]
                phrases = [str(x) for x in z["phrases"]]
                made_with = str(z["weights_sha256"])
                # Files made before pooled banks existed have no step: 20 ms frames.
                step = int(z["frame_step"]) if "frame_step" in z.files else 1
        except FileNotFoundError:
            raise TemplatesError(f"{path.name} missing") from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise TemplatesError(f"{path.name} unreadable ({exc})") from None
        if fmt not in (1, TEMPLATES_FORMAT):
            raise TemplatesError(f"{path.name} is format {fmt}, not 1 or {TEMPLATES_FORMAT}")
        if made_with != weights_sha256:
            raise OtherWeightsError(f"{path.name} was made with other Whisper weights "
                                 f"({made_with[:12]}..., running {weights_sha256[:12]}...): "
                                 "enroll the wearer again")
        if takes is None or len(takes) != len(labels):
            raise TemplatesError(f"{path.name}: arrays of the wrong shape")
        known = set(intents) | {NONE_LABEL}
        if unknown := sorted(set(labels) - known):
            raise TemplatesError(f"{path.name}: labels that are no intent: {unknown}")
        try:
            return cls(takes, labels, phrases, made_with, step)
        except TemplatesError as exc:
            raise TemplatesError(f"{path.name}: {exc}") from None
