"""A wearer's own takes as templates: the whisper engine's second opinion for that wearer.

Why templates and not a fine-tune: Whisper's decoder cannot be retrained on a Pi in
minutes, and the wearer gives only three takes per command. What the takes can do is say
what *this* voice sounds like saying each command. Each enrollment take is kept as the
sequence of Whisper's own encoder states (384 numbers per 20 ms, the same states the
decoder reads), and an utterance Whisper could not read as a command is compared with
every take by dynamic time warping. The encoder was trained on 680 000 hours of real,
noisy speech, so its states of "robot, sit" in a fan are still close to the wearer's quiet
take: on the tune voices this took fan 5 dB from 23.8 % to 9.5 % IER (docs/wearers.md).

The templates only ever *rescue* an utterance Whisper left without a command and was not
sure about; they never override a command Whisper heard, nor a text it was sure of ("robot,
what time is it" written at mean log p -0.1 stays a non-command, however close it sounds
to a take). The wearer's own negative takes ("robot, how are you today") are templates of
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

import numpy as np

log = logging.getLogger(__name__)

TEMPLATES_FILE = "whisper_templates.npz"
TEMPLATES_FORMAT = 1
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


@dataclasses.dataclass(frozen=True)
class TemplateMatch:
    intent: str
    phrase: str  # what the nearest take said ("robot, stand up")
    distance: float
    margin: float  # to the nearest take of another command
    negative_margin: float  # to the nearest negative take (inf without negatives)

    @property
    def accepted(self) -> bool:
        return (self.distance <= MAX_DISTANCE and self.margin >= MIN_MARGIN
                and self.negative_margin >= MIN_NEGATIVE_MARGIN)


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


class WearerTemplates:
    """The wearer's takes as encoder-state sequences, with the intent each one said
    (``"none"`` for the negatives)."""

    def __init__(self, takes: Sequence[np.ndarray], labels: Sequence[str],
                 phrases: Sequence[str], weights_sha256: str) -> None:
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
        as_array = np.array(self.labels)
        self._takes_of = {lab: np.flatnonzero(as_array == lab) for lab in set(self.labels)}

    @property
    def intents(self) -> list[str]:
        return list(self._commands)

    def match(self, encoded: np.ndarray) -> TemplateMatch | None:
        """The nearest command take and its margins; None for too short an utterance or
        a bank with fewer than two commands (no margin can be measured)."""
        q = np.asarray(encoded, dtype=np.float32)
        if q.ndim != 2 or q.shape[1] != self.bank.shape[2] or len(q) < MIN_FRAMES \
                or len(self._commands) < 2:
            return None
        costs = dtw_costs(q[:MAX_FRAMES], self.bank, self.lengths)
        best = {lab: int(idx[np.argmin(costs[idx])]) for lab, idx in self._takes_of.items()}
        ranked = sorted(self._commands, key=lambda lab: costs[best[lab]])
        first, second = best[ranked[0]], best[ranked[1]]
        negative = float(costs[best[NONE_LABEL]]) if NONE_LABEL in best else np.inf
        d = float(costs[first])
        return TemplateMatch(ranked[0], self.phrases[first], d, float(costs[second]) - d,
                             negative - d)

    def save(self, path: Path) -> None:
        buf = io.BytesIO()
        np.savez(buf, format=np.array(TEMPLATES_FORMAT), bank=self.bank, lengths=self.lengths,
                 labels=np.array(self.labels), phrases=np.array(self.phrases),
                 weights_sha256=np.array(self.weights_sha256))
        path.write_bytes(buf.getvalue())

    @classmethod
    def load(cls, path: Path, weights_sha256: str, intents: Iterable[str]) -> WearerTemplates:
        """Checked: format, shapes, labels that are intents of the vocabulary, and the
        Whisper weights they were made with."""
        try:
            with np.load(path, allow_pickle=False) as z:
                fmt = int(z["format"])
                bank, lengths = z["bank"], z["lengths"]
                labels = [str(x) for x in z["labels"]]
                phrases = [str(x) for x in z["phrases"]]
                made_with = str(z["weights_sha256"])
        except FileNotFoundError:
            raise TemplatesError(f"{path.name} missing") from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise TemplatesError(f"{path.name} unreadable ({exc})") from None
        if fmt != TEMPLATES_FORMAT:
            raise TemplatesError(f"{path.name} is format {fmt}, not {TEMPLATES_FORMAT}")
        if made_with != weights_sha256:
            raise TemplatesError(f"{path.name} was made with other Whisper weights "
                                 f"({made_with[:12]}..., running {weights_sha256[:12]}...): "
                                 "enroll the wearer again")
        if bank.ndim != 3 or lengths.shape != (len(bank),) or lengths.max(initial=0) > \
                bank.shape[1] or lengths.min(initial=0) < 0:
            raise TemplatesError(f"{path.name}: arrays of the wrong shape")
        known = set(intents) | {NONE_LABEL}
        if unknown := sorted(set(labels) - known):
            raise TemplatesError(f"{path.name}: labels that are no intent: {unknown}")
        try:
            return cls([bank[i, : int(n)] for i, n in enumerate(lengths)], labels, phrases,
                       made_with)
        except TemplatesError as exc:
            raise TemplatesError(f"{path.name}: {exc}") from None
