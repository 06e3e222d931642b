"""``make prompts``: render the phrase list to WAV files at build time (``python -m
appliance.feedback.prompt_render``).

The device carries no synthesizer: it plays these files. Each phrase is spoken by the
language's eSpeak NG voice, trimmed of leading and trailing silence (a prompt that starts
with 100 ms of nothing is 100 ms of latency), normalised to a -3 dBFS peak and given 5 ms
fades (no click). The wake earcon is computed, not synthesized: two short rising tones.
``manifest.json`` records each file's phrase and SHA-256, so the voice process can refuse a
file that is missing, corrupt or out of date with the phrase list.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from appliance.feedback.outcomes import WAKE
from appliance.feedback.prompt_list import PromptLanguage, load_prompt_list
from appliance.speech.capture import SAMPLE_RATE_HZ, write_wav

PACKAGED_PROMPTS_DIR = Path(__file__).resolve().parent / "data" / "prompts"
MANIFEST = "manifest.json"
MANIFEST_VERSION = 1
PEAK_DBFS = -3.0
FADE_S = 0.005
KEEP_SILENCE_S = 0.02
SILENCE_DBFS = -45.0


def file_name(outcome: str) -> str:
    return outcome.replace(".", "_") + ".wav"


def sha256_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def earcon(rate_hz: int = SAMPLE_RATE_HZ) -> np.ndarray:
    """Two 70 ms tones a fifth apart (880 Hz, 1320 Hz): short, unlike speech (RNNoise gives a
    pure tone a low speech probability), and heard over walking noise."""
    parts = []
    for freq_hz in (880.0, 1320.0):
        t = np.arange(int(0.07 * rate_hz)) / rate_hz
        parts.append(np.sin(2 * np.pi * freq_hz * t))
        parts.append(np.zeros(int(0.02 * rate_hz)))
    return _finish(np.concatenate(parts[:-1]), rate_hz)


def _finish(x: np.ndarray, rate_hz: int) -> np.ndarray:
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    if peak == 0.0:
        raise ValueError("silent prompt")
    y = x / peak * 10 ** (PEAK_DBFS / 20)
    n = min(int(FADE_S * rate_hz), len(y) // 2)
    ramp = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, n))
    y[:n] *= ramp
    y[len(y) - n:] *= ramp[::-1]
    return np.round(y * 32767).astype(np.int16)


def trim_silence(x: np.ndarray, rate_hz: int = SAMPLE_RATE_HZ) -> np.ndarray:
    """Cut what is more than 45 dB below the peak at both ends, keeping 20 ms."""
    a = np.abs(x.astype(np.float64))
    loud = np.flatnonzero(a > a.max() * 10 ** (SILENCE_DBFS / 20))
    keep = int(KEEP_SILENCE_S * rate_hz)
    return x[max(0, loud[0] - keep): loud[-1] + keep + 1]


def espeak_version() -> str:
    try:
        out = subprocess.run(["espeak-ng", "--version"], capture_output=True, text=True,
                             timeout=30).stdout
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return " ".join(out.split()[:4])


def render_language(lang: PromptLanguage, out_dir: Path) -> dict:
    """Render every phrase of ``lang`` and the earcon into ``out_dir``; returns the manifest."""
    from appliance.speech.tts import Voice, check_installed, synthesize

    check_installed({"espeak"})  # SynthesizerMissing says: apt-get install espeak-ng
    voice = Voice("espeak", lang.espeak_voice, speed_wpm=lang.speed_wpm)
    out_dir.mkdir(parents=True, exist_ok=True)
    entries: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        spoken: dict[str, np.ndarray] = {}
        for outcome, phrase in sorted(lang.phrases.items()):
            if phrase not in spoken:
                raw = synthesize(voice, phrase, Path(tmp)).astype(np.float64)
                spoken[phrase] = _finish(trim_silence(raw), SAMPLE_RATE_HZ)
            entries[outcome] = {"phrase": phrase, "samples": spoken[phrase]}
    entries[WAKE] = {"phrase": "", "samples": earcon()}
    manifest: dict = {"version": MANIFEST_VERSION, "language": lang.name,
                      "espeak_voice": lang.espeak_voice, "speed_wpm": lang.speed_wpm,
                      "renderer": espeak_version(), "sample_rate_hz": SAMPLE_RATE_HZ,
                      "prompts": {}}
    for old in out_dir.glob("*.wav"):
        old.unlink()
    for outcome, entry in sorted(entries.items()):
        path = out_dir / file_name(outcome)
        write_wav(path, entry["samples"])
        manifest["prompts"][outcome] = {
            "phrase": entry["phrase"], "file": path.name, "sha256": sha256_of(path),
            "duration_s": round(len(entry["samples"]) / SAMPLE_RATE_HZ, 3)}
    (out_dir / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return manifest


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Render config/prompts.toml to WAV prompts.")
    p.add_argument("--prompts", metavar="TOML", help="phrase list (default: shipped)")
    p.add_argument("--out", metavar="DIR", default=str(PACKAGED_PROMPTS_DIR),
                   help="one folder per language is written here (default: the package's)")
    args = p.parse_args(argv)
    from appliance.settings import ConfigError
    from appliance.speech.tts import SynthesizerMissing

    try:
        prompts = load_prompt_list(args.prompts)
        for lang in prompts.languages.values():
            manifest = render_language(lang, Path(args.out) / lang.name)
            total = sum(e["duration_s"] for e in manifest["prompts"].values())
            longest = max(manifest["prompts"].items(), key=lambda kv: kv[1]["duration_s"])
            print(f"prompts {lang.name}: {len(manifest['prompts'])} files "
                  f"({manifest['renderer']}, voice {lang.espeak_voice}), {total:.1f} s in all, "
                  f"longest {longest[0]} {longest[1]['duration_s']:.2f} s")
    except (ConfigError, SynthesizerMissing) as exc:
        print(f"prompts: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
