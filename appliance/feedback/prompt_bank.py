"""The rendered prompts, loaded and checked once at start of the voice process.

A file that is missing, unreadable, altered since rendering (SHA-256 of the manifest) or
rendered from another phrase than the phrase list now says is a ``PromptError`` naming the
file. The voice process then runs silent (the LEDs still show every decision) rather than
play the wrong words or none at random.
"""

from __future__ import annotations

import hashlib
import json
import struct
import wave
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from appliance.feedback.outcomes import OUTCOMES, WAKE
from appliance.feedback.prompt_list import PromptLanguage
from appliance.feedback.prompt_render import MANIFEST, MANIFEST_VERSION, PACKAGED_PROMPTS_DIR
from appliance.speech.capture import to_pcm16

MAX_PROMPT_S = 4.0


class PromptError(RuntimeError):
    """The prompts cannot be used (one line naming the file and what is wrong)."""


@dataclass(frozen=True)
class PromptBank:
    """Outcome -> mono int16 samples at ``rate_hz``, volume already applied."""

    rate_hz: int
    sounds: MappingProxyType[str, np.ndarray]
    phrases: MappingProxyType[str, str]
    directory: Path

    def sound(self, outcome: str) -> np.ndarray:
        return self.sounds[outcome]


def _read_pcm16(path: Path) -> tuple[np.ndarray, int]:
    try:
        with wave.open(str(path), "rb") as w:
            if w.getnchannels() != 1 or w.getsampwidth() != 2:
                raise PromptError(f"{path}: must be mono 16-bit PCM")
            rate = w.getframerate()
            raw = w.readframes(w.getnframes())
            data = np.frombuffer(raw[: len(raw) // 2 * 2], "<i2").astype(np.int16)
    except FileNotFoundError:
        raise PromptError(f"{path}: prompt file missing (run `make prompts`)") from None
    except (wave.Error, EOFError, OSError, RuntimeError, ValueError, struct.error) as exc:
        # RuntimeError: wave's chunk reader on a chunk that claims more than the file has
        raise PromptError(f"{path}: not a readable WAV file "
                          f"({exc or type(exc).__name__})") from None
    return data, rate


def load_prompt_bank(language: PromptLanguage, directory: Path | None = None,
                     volume_db: float = 0.0) -> PromptBank:
    """Load ``directory/<language>/`` (default: the package's) and check it against the
    phrase list; raises ``PromptError``."""
    folder = (directory or PACKAGED_PROMPTS_DIR) / language.name
    manifest_path = folder / MANIFEST
    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise PromptError(f"{manifest_path}: missing (run `make prompts`)") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise PromptError(f"{manifest_path}: unreadable ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("version") != MANIFEST_VERSION:
        raise PromptError(f"{manifest_path}: not a version {MANIFEST_VERSION} prompt manifest "
                          "(run `make prompts`)")
    entries = manifest.get("prompts")
    if not isinstance(entries, dict):
        raise PromptError(f"{manifest_path}: no prompts table")
    gain = 10.0 ** (volume_db / 20.0)
    sounds: dict[str, np.ndarray] = {}
    rate_hz = 0
    for outcome in sorted(OUTCOMES):
        entry = entries.get(outcome)
        if not isinstance(entry, dict) or not isinstance(entry.get("file"), str):
            raise PromptError(f"{manifest_path}: no prompt for {outcome} (run `make prompts`)")
        want = "" if outcome == WAKE else language.phrases[outcome]
        if entry.get("phrase") != want:
            raise PromptError(f"{folder / entry['file']}: rendered from "
                              f"{entry.get('phrase')!r}, but the phrase list says {want!r} "
                              "(run `make prompts`)")
        path = folder / Path(entry["file"]).name  # never outside the folder
        try:
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
        except FileNotFoundError:
            raise PromptError(f"{path}: prompt file missing (run `make prompts`)") from None
        except OSError as exc:
            raise PromptError(f"{path}: unreadable ({exc.strerror})") from None
        if digest != entry.get("sha256"):
            raise PromptError(f"{path}: checksum differs from {manifest_path.name} (corrupt "
                              "or edited; run `make prompts`)")
        samples, rate = _read_pcm16(path)
        if rate_hz and rate != rate_hz:
            raise PromptError(f"{path}: {rate} Hz, the other prompts are {rate_hz} Hz")
        rate_hz = rate
        if not 0 < samples.size <= MAX_PROMPT_S * rate:
            raise PromptError(f"{path}: {samples.size / max(rate, 1):.2f} s long (1 sample to "
                              f"{MAX_PROMPT_S:g} s expected)")
        scaled = to_pcm16(samples * gain)
        scaled.setflags(write=False)
        sounds[outcome] = scaled
    return PromptBank(rate_hz, MappingProxyType(sounds),
                      MappingProxyType(dict(language.phrases)), folder)
