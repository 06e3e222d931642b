"""The English language resources shipped inside the package (Snips' resource folder layout).

Snips NLU normally downloads its language resources; this project ships its own small folder
instead (``resources/en``: metadata.json, stop_words.txt, noise.txt and empty stems, gazetteer
and word-cluster files), so nothing is fetched at run time and both engines read the same stop
words and noise. The stop-word list is deliberately short (politeness and filler words only, no
negations and no particles such as "up" or "down") because the lookup stage drops stop words
before matching: a long list would make "stand by me" match "stand".
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

RESOURCES_DIR: Path = Path(__file__).resolve().parent / "resources" / "en"


@dataclass(frozen=True)
class LanguageResources:
    """Stop words (one per line) and the noise word sequence (whitespace separated)."""

    stop_words: frozenset[str]
    noise: tuple[str, ...]
    directory: Path


def load_language_resources(directory: Path = RESOURCES_DIR) -> LanguageResources:
    """Read stop words and noise the way ``snips_nlu.resources`` does."""
    with (directory / "metadata.json").open(encoding="utf-8") as fh:
        metadata = json.load(fh)
    stop_words_path = (directory / metadata["stop_words"]).with_suffix(".txt")
    noise_path = (directory / metadata["noise"]).with_suffix(".txt")
    with stop_words_path.open(encoding="utf-8") as fh:
        stop_words = frozenset(line.strip() for line in fh if line)
    with noise_path.open(encoding="utf-8") as fh:
        noise = tuple(word for line in fh for word in line.split())
    return LanguageResources(stop_words=stop_words, noise=noise, directory=directory)
