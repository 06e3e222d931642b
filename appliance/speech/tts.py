"""Text-to-speech for making training and evaluation speech: one ``Voice`` type over the
synthesizers Debian packages (eSpeak NG, MBROLA through eSpeak NG, Flite, Festival,
RHVoice, SVOX Pico), each called as its command-line program.

Speaking rate and pitch vary per utterance: eSpeak NG takes them natively; for the others
sox's ``tempo`` (rate without pitch) and ``pitch`` (cents) effects are applied afterwards.
Output is always 16 kHz mono int16 (``capture.read_wav`` resamples).

A synthesizer that is not installed raises ``SynthesizerMissing`` naming the package to
install: training must not silently go on with fewer voices.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from appliance.speech.capture import read_wav

#: synthesizer -> (program, Debian package(s) that provide it and its voices)
SYNTHESIZERS: dict[str, tuple[str, str]] = {
    "espeak": ("espeak-ng", "espeak-ng"),
    "mbrola": ("espeak-ng", "espeak-ng mbrola mbrola-us1 mbrola-us2 mbrola-us3 mbrola-en1"),
    "flite": ("flite", "flite"),
    "festival": ("text2wave", "festival festvox-kallpc16k festvox-rablpc16k festvox-us-slt-hts"),
    "rhvoice": ("RHVoice-test", "rhvoice rhvoice-english"),
    "pico": ("pico2wave", "libttspico-utils (Debian non-free)"),
}

#: Reserved for acceptance testing (never train, tune or evaluate on them): eSpeak NG's
#: en-gb-scotland and en-029 with any variant, en-us+f3, and the Piper voice joe.
def is_reserved(engine: str, name: str) -> bool:
    base = name.split("+")[0]
    if engine == "espeak":
        return base == "en-gb-scotland" or base.startswith("en-029") or name == "en-us+f3"
    return engine == "piper" and "joe" in name


class SynthesizerMissing(RuntimeError):
    """A synthesizer (or one of its voices) is not installed: says what to install."""


@dataclass(frozen=True)
class Voice:
    engine: str  # a key of SYNTHESIZERS
    name: str  # the synthesizer's voice name (eSpeak: voice[+variant])
    speed_wpm: int = 160  # eSpeak's rate; others: 160 = the voice's own rate
    pitch: int = 50  # eSpeak's 0-99 pitch; others: 50 = unchanged

    def __post_init__(self) -> None:
        if self.engine not in SYNTHESIZERS:
            raise ValueError(f"unknown synthesizer {self.engine!r}")
        if is_reserved(self.engine, self.name):
            raise ValueError(f"voice {self.engine}:{self.name} is reserved for acceptance "
                             "testing")

    @property
    def label(self) -> str:
        return f"{self.engine}-{self.name.replace('+', '_')}-{self.speed_wpm}"


def check_installed(engines: set[str]) -> None:
    """Raise ``SynthesizerMissing`` for the first synthesizer of ``engines`` not installed."""
    for engine in sorted(engines):
        program, package = SYNTHESIZERS[engine]
        if shutil.which(program) is None:
            raise SynthesizerMissing(f"synthesizer {engine!r} not found ({program}); install "
                                     f"it: apt-get install {package}")


def _command(voice: Voice, text: str, out: Path) -> tuple[list[str], str | None]:
    """The command line and its stdin text."""
    if voice.engine in ("espeak", "mbrola"):
        return (["espeak-ng", "-v", voice.name, "-s", str(voice.speed_wpm), "-p",
                 str(voice.pitch), "-w", str(out), text], None)
    if voice.engine == "flite":
        return ["flite", "-voice", voice.name, "-t", text, "-o", str(out)], None
    if voice.engine == "festival":
        return ["text2wave", "-eval", f"(voice_{voice.name})", "-o", str(out)], text
    if voice.engine == "rhvoice":
        return ["RHVoice-test", "-p", voice.name, "-o", str(out)], text
    if voice.engine == "pico":
        return ["pico2wave", "-l", voice.name, "-w", str(out), text], None
    raise ValueError(voice.engine)


def synthesize(voice: Voice, text: str, tmp: Path) -> np.ndarray:
    """``text`` spoken by ``voice`` as 16 kHz mono int16."""
    out = tmp / f"tts-{voice.engine}.wav"
    cmd, stdin = _command(voice, text, out)
    try:
        r = subprocess.run(cmd, input=stdin, capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        raise SynthesizerMissing(f"{voice.engine} voice {voice.name!r} gave no audio for "
                                 f"{text!r} within 300 s") from None
    except FileNotFoundError:
        program, package = SYNTHESIZERS[voice.engine]
        raise SynthesizerMissing(f"{program} not found; install it: apt-get install {package}"
                                 ) from None
    if r.returncode != 0 or not out.is_file() or out.stat().st_size < 100:
        raise SynthesizerMissing(f"{voice.engine} voice {voice.name!r} failed "
                                 f"({r.stderr.strip()[:200]}); install: apt-get install "
                                 f"{SYNTHESIZERS[voice.engine][1]}")
    natively_varied = voice.engine in ("espeak", "mbrola")
    effects: list[str] = []
    if not natively_varied and voice.speed_wpm != 160:
        effects += ["tempo", "-s", f"{voice.speed_wpm / 160:.3f}"]
    if not natively_varied and voice.pitch != 50:
        effects += ["pitch", str(int((voice.pitch - 50) * 8))]  # +-400 cents over 0..99
    if effects:
        varied = tmp / f"tts-{voice.engine}-fx.wav"
        # -R: repeatable dither, so that a voice says a text the same way every run (the
        # voice bank and the training set are rebuilt bit for bit from their seeds).
        subprocess.run(["sox", "-R", str(out), str(varied), *effects], check=True,
                       capture_output=True)
        out = varied
    return read_wav(out)
