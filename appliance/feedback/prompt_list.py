"""The phrase list (``config/prompts.toml``): what is said for each outcome, per language.

It is read by ``make prompts`` (to render the WAV files), by the voice process (to check the
rendered files say what the list says) and by ``exovoice check-config``. One table per
language: the eSpeak NG voice and rate that render it, and ``phrases``, one per outcome.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from appliance.feedback.outcomes import OUTCOMES, WAKE
from appliance.settings import ConfigError, Section, load_toml

_PACKAGE_DIR = Path(__file__).resolve().parent
_PHRASE_RE = re.compile(r"[a-z][a-z' -]*(, ?[a-z][a-z' -]*)*\Z")
_VOICE_RE = re.compile(r"[A-Za-z0-9_+-]{1,40}\Z")
MAX_WORDS = 6


def default_prompts_path() -> Path:
    """``config/prompts.toml`` in a checkout, else the packaged byte-identical copy (a test
    checks they are the same, as for the intents file)."""
    root = _PACKAGE_DIR.parents[1]
    checkout_copy = root / "config" / "prompts.toml"
    if checkout_copy.is_file() and (root / "pyproject.toml").is_file():
        return checkout_copy
    return _PACKAGE_DIR / "data" / "prompts.toml"


@dataclass(frozen=True)
class PromptLanguage:
    name: str  # the table name, e.g. "en"
    espeak_voice: str
    speed_wpm: int
    phrases: MappingProxyType[str, str]  # outcome -> phrase, every outcome but ``wake``


@dataclass(frozen=True)
class PromptList:
    languages: MappingProxyType[str, PromptLanguage]
    source: str

    def language(self, name: str) -> PromptLanguage:
        if name not in self.languages:
            raise ConfigError("feedback.language", f"{name!r} is not a table of {self.source} "
                              f"(it has: {', '.join(sorted(self.languages)) or 'none'})")
        return self.languages[name]


def parse_prompt_list(data: Any, source: str, wake_word: str = "robot") -> PromptList:
    """Validate the whole file; every refusal names the key."""
    if not isinstance(data, dict) or not data:
        raise ConfigError("(file)", "must have one table per language, e.g. [en]", source)
    wake = set(wake_word.lower().split())
    languages: dict[str, PromptLanguage] = {}
    for name, table in data.items():
        if not re.fullmatch(r"[a-z]{2}(_[a-z]{2})?", name):
            raise ConfigError(name, "a language table is named like en or en_us", source)
        s = Section(table, name, source)
        voice = s.string("espeak_voice", "en-us")
        if not _VOICE_RE.match(voice):
            raise s.error("espeak_voice", "an eSpeak NG voice name such as en-us")
        speed = s.integer("speed_wpm", 170, min_value=80, max_value=260)
        ps = s.section("phrases")
        raw = ps.raw_items()
        phrases: dict[str, str] = {}
        for outcome, phrase in raw.items():
            if outcome == WAKE:
                raise ps.error(outcome, "the wake earcon is a tone, not a phrase; remove it")
            if outcome not in OUTCOMES:
                raise ps.error(outcome, "no such outcome (appliance/feedback/outcomes.py)")
            if not isinstance(phrase, str):
                raise ps.error(outcome, "must be a string")
            text = phrase.strip().lower()
            if not _PHRASE_RE.match(text) or len(text.replace(",", " ").split()) > MAX_WORDS:
                raise ps.error(outcome, f"{phrase!r}: at most {MAX_WORDS} plain words "
                               "(letters, spaces, hyphens, apostrophes, commas)")
            if wake & set(re.split(r"[ ,-]+", text)):
                raise ps.error(outcome, f"{phrase!r} contains the wake word {wake_word!r}: "
                               "the recogniser would hear the appliance address itself")
            phrases[outcome] = text
        missing = sorted(OUTCOMES - {WAKE} - set(phrases))
        if missing:
            raise ps.error(missing[0], "no phrase for this outcome"
                           + (f" (nor for {len(missing) - 1} more)" if len(missing) > 1 else ""))
        s.reject_unknown()
        languages[name] = PromptLanguage(name, voice, speed, MappingProxyType(phrases))
    return PromptList(MappingProxyType(languages), source)


def load_prompt_list(path: str | Path | None = None, wake_word: str = "robot") -> PromptList:
    p = Path(path) if path is not None else default_prompts_path()
    return parse_prompt_list(load_toml(p), str(p), wake_word)
