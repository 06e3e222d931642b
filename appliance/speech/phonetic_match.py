"""The command phrase that sounds nearest to what a free-text recogniser wrote.

Whisper writes what it heard as English words, and a word it mishears is most often one that
sounds almost the same: "Robot, work forward." for "robot, walk forward", "pick up the face"
for "pick up the pace", "hot, so fast" for "not so fast". The exact-phrase reading refuses all
of those (``engine_whisper``). This compares the sounds instead: the words after the wake
word and every command phrase are spelt in phones from CMUdict (the pronunciation dictionary
inside the ``pocketsphinx`` wheel), and a phrase is taken only when at most a quarter of its
phones differ, every phrase of another intent is clearly farther (``MAX_DISTANCE``,
``MIN_MARGIN``, chosen on the tune voices: docs/speech.md), and no phrase of another intent
is among the words themselves.

Why hand-written: the lookup is a binary search in the memory-mapped dictionary (sorted by
word) rather than a dict of its 135 000 words, which would cost the voice process about 20 MB
for the handful of words an utterance has. The distance is the one the evaluation's WER uses
(``edit_distance``), over phones.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import mmap
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from appliance.speech.edit_distance import edit_distance, edit_distance_rows

#: A phrase is the nearest only when at most this share of its phones must change (1 in 4:
#: "haul" for "halt"), and the nearest phrase of any other intent is MIN_MARGIN farther.
#: Chosen on the tune voices only (docs/speech.md): 0.25 rescued 15 commands and fired on
#: nothing; 0.3 fired "robot, stay here" as a stop and "robot, hurry up" as stand.
MAX_DISTANCE = 0.25
MIN_MARGIN = 0.1


def default_dictionary() -> Path:
    """CMUdict of the pocketsphinx wheel (the file the pocketsphinx engine reads), found
    without importing pocketsphinx: its library would cost the voice process 3-4 MB."""
    spec = importlib.util.find_spec("pocketsphinx")
    if spec is None or not spec.submodule_search_locations:
        raise OSError("the pocketsphinx package (and its dictionary) is not installed")
    return (Path(next(iter(spec.submodule_search_locations))) / "model" / "en-us"
            / "cmudict-en-us.dict")


class Pronunciations:
    """Word -> phones from a CMUdict-format file sorted by word (alternates "(2)" after the
    first, which is the one used). Words it lacks give None."""

    def __init__(self, path: Path) -> None:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            self._map = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) if size else None
        self._size = size
        self._cache: dict[str, tuple[str, ...] | None] = {}

    def _line_at(self, pos: int) -> tuple[int, bytes]:
        """The line that contains byte ``pos``: its start and its text."""
        assert self._map is not None
        start = self._map.rfind(b"\n", 0, pos) + 1
        end = self._map.find(b"\n", start)
        return start, self._map[start : end if end >= 0 else self._size]

    def phones(self, word: str) -> tuple[str, ...] | None:
        if word in self._cache:
            return self._cache[word]
        found = None
        key = word.encode("utf-8", "replace")
        if self._map is not None and key and b" " not in key:
            lo, hi = 0, self._size  # bisect on line starts: the first line whose word >= key
            while lo < hi:
                mid = (lo + hi) // 2
                start, line = self._line_at(mid)
                head = line.split(b" ", 1)[0].split(b"(", 1)[0]
                if head < key:
                    nxt = self._map.find(b"\n", start)
                    lo = nxt + 1 if nxt >= 0 else self._size
                else:
                    hi = start
            if lo < self._size:
                _, line = self._line_at(lo)
                name, _, pron = line.decode("utf-8", "replace").partition(" ")
                if name == word and pron.strip():
                    found = tuple(pron.split())
        if len(self._cache) < 4096:
            self._cache[word] = found
        return found

    def spell(self, words: Iterable[str]) -> tuple[str, ...] | None:
        """The phones of the words in turn; None if one is not in the dictionary."""
        out: list[str] = []
        for w in words:
            p = self.phones(w)
            if p is None:
                return None
            out.extend(p)
        return tuple(out)


@dataclasses.dataclass(frozen=True)
class PhoneticMatch:
    intent: str
    phrase: str
    distance: float  # phones to change, per phone of the phrase
    margin: float  # to the nearest phrase of another intent
    # A phrase of another intent said among the words ("slow" in "slow forward", nearest
    # "go forward"): words that mean two things are not settled by their sound.
    conflict: str | None = None

    @property
    def accepted(self) -> bool:
        return (self.distance <= MAX_DISTANCE and self.margin >= MIN_MARGIN
                and self.conflict is None)


class PhraseMatcher:
    """Every command phrase spelt once at start; ``nearest`` for the words after the wake
    word. A phrase with a word the dictionary lacks is left out (it can still be heard
    exactly)."""

    def __init__(self, intent_of: Mapping[str, str], pronunciations: Pronunciations,
                 trailing_fillers: Sequence[str] = ()) -> None:
        self._pron = pronunciations
        self._phrases: list[tuple[str, str, tuple[str, ...]]] = []
        for phrase, intent in intent_of.items():
            phones = pronunciations.spell(phrase.split())
            if phones:
                self._phrases.append((phrase, intent, phones))
        # The candidates are also picked among the phrases said with a filler after them
        # ("speed up now"): a misheard filler stays in the words ("Robot, speed up down."),
        # and the phrase without it is then neither the nearest nor what was said.
        spelt = [(filler, tail) for filler in trailing_fillers
                 if (tail := pronunciations.phones(filler))]
        self._fillers = [filler for filler, _ in spelt]
        self._filler_phones = [tail for _, tail in spelt]

    def nearest(self, words: Sequence[str]) -> PhoneticMatch | None:
        """None when a word is not in the dictionary, or there is no phrase of two intents."""
        heard = self._pron.spell(words)
        if not heard:
            return None
        scored = sorted((edit_distance(heard, phones) / len(phones), phrase, intent)
                        for phrase, intent, phones in self._phrases)
        if not scored:
            return None
        d1, phrase, intent = scored[0]
        d2 = next((d for d, _, other in scored if other != intent), None)
        if d2 is None:
            return None
        said = f" {' '.join(words)} "
        conflict = next((p for p, other, _ in self._phrases
                         if other != intent and f" {p} " in said), None)
        return PhoneticMatch(intent, phrase, d1, d2 - d1, conflict)

    def nearest_of_each_intent(self, words: Sequence[str]) -> dict[str, str]:
        """For every intent, its phrase that sounds nearest to ``words``: the candidates the
        audio then decides between (``engine_whisper``, the phrases scored against the audio).
        A phrase may come with one of the trailing fillers after it ("speed up now").
        Words the dictionary lacks are left out here, as this only picks candidates; with
        none left, every intent's first phrase."""
        known = [p for w in words if (p := self._pron.phones(w)) is not None]
        heard = tuple(ph for p in known for ph in p)
        nearest: dict[str, tuple[float, str]] = {}
        for phrase, intent, phones in self._phrases:
            said, d = phrase, 0.0
            if heard:
                plain, tails = _distances_with_tails(phones, heard, self._filler_phones)
                distance = plain
                for filler, with_filler in zip(self._fillers, tails, strict=True):
                    if with_filler < distance:
                        said, distance = f"{phrase} {filler}", with_filler
                # Per phone of the phrase itself: a filler is taken when it matches heard
                # phones, not for the length it adds.
                d = distance / len(phones)
            if intent not in nearest or d < nearest[intent][0]:
                nearest[intent] = (d, said)
        return {intent: phrase for intent, (_, phrase) in nearest.items()}


def _distances_with_tails(ref: Sequence[str], hyp: Sequence[str],
                          tails: Sequence[Sequence[str]]) -> tuple[int, list[int]]:
    """Edit distance of ``hyp`` to ``ref`` and to ``ref`` followed by each of ``tails``, in one
    pass over ``ref``: the candidates' fillers cost only their own phones."""
    last = edit_distance_rows(list(range(len(hyp) + 1)), ref, hyp)
    return last[-1], [edit_distance_rows(last, tail, hyp, len(ref))[-1] for tail in tails]
