"""Levenshtein distance over sequences: words for the evaluation's WER, phones for the
reading by sound (``phonetic_match``), which runs on the device.

Its own module so that the voice process does not import the evaluation to read a text by
its sound. Written here (a dozen lines) because the phone matcher needs what a library's
distance does not give: the table's last row, continued from a shared start, so a phrase and
each filler after it are scored in one pass.
"""

from __future__ import annotations

from collections.abc import Sequence


def edit_distance(ref: Sequence[str], hyp: Sequence[str]) -> int:
    """Levenshtein distance of two sequences (words for WER; phones in phonetic_match)."""
    return edit_distance_rows(list(range(len(hyp) + 1)), ref, hyp)[-1]


def edit_distance_rows(prev: list[int], ref: Sequence[str], hyp: Sequence[str],
                       done: int = 0) -> list[int]:
    """The last row of the distance table after ``ref``, continued from ``prev``, the row
    after ``done`` items of the reference: so a reference that goes on in several ways
    (phonetic_match: a phrase, then each filler) shares the rows of its common start."""
    for i, r in enumerate(ref, done + 1):
        cur = [i] + [0] * len(hyp)
        for j, h in enumerate(hyp, 1):
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (r != h))
        prev = cur
    return prev
