"""Tokenisation and normalisation as Snips NLU does them (``snips_nlu_utils``, a Rust library).

The built-in engine must see the same tokens as the real Snips engine, otherwise the two would
disagree on lookups and tf-idf features. ``snips_nlu_utils.tokenize_light`` keeps runs of word
characters and a few symbols (``! ? $ % &`` and currency signs) as tokens and drops every other
punctuation mark and whitespace; its ``normalize`` lower-cases and strips diacritics. This module
reproduces that behaviour with the standard library (checked against the real library by the
parity test).
"""

from __future__ import annotations

import unicodedata

# A token is a run of word characters in the sense of the Rust ``regex`` crate's ``\w``
# (letters, marks, decimal digits, connector punctuation such as "_") or one kept symbol.
# Apostrophes split words: "don't" -> "don", "t"; "½" (category No) is dropped.
_WORD_CATEGORIES = frozenset({"Lu", "Ll", "Lt", "Lm", "Lo", "Mn", "Mc", "Me", "Nd", "Pc"})


def _is_kept_symbol(char: str) -> bool:
    return char in "!?$%&" or unicodedata.category(char) == "Sc"


def tokenize_light(text: str) -> list[str]:
    """Split ``text`` into Snips-style tokens (original case kept)."""
    tokens: list[str] = []
    word: list[str] = []
    for char in text:
        if unicodedata.category(char) in _WORD_CATEGORIES:
            word.append(char)
            continue
        if word:
            tokens.append("".join(word))
            word = []
        if _is_kept_symbol(char):
            tokens.append(char)
    if word:
        tokens.append("".join(word))
    return tokens


def normalize(text: str) -> str:
    """Lower-case and strip diacritics ("Café" -> "cafe"), as ``snips_nlu_utils.normalize``."""
    decomposed = unicodedata.normalize("NFD", text.lower())
    stripped = "".join(c for c in decomposed if not unicodedata.combining(c))
    return unicodedata.normalize("NFC", stripped)
