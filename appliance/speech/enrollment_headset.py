"""The live enrollment: spoken prompts and recording through the headset, progress on the
panel's LEDs.

Prompts ("say: robot, stand up", "again, please: too quiet") are WAV files rendered at build
time by ``make prompts`` into ``appliance/feedback/data/prompts/<language>/enroll/``, with a
manifest of their phrases and sha256; the device carries no synthesizer. After each prompt the
wake earcon marks "speak now", and a fixed window is recorded (commands 3.5 s, sentences 5 s,
the background 10 s): a fixed window keeps the session's length predictable (the estimate in
docs/wearers.md) and the take check trims it.

The LEDs (the panel's, through gpiozero): "walking" blinks slowly while a take is recorded,
"command" flashes when a take is kept, "refused" flashes three times when it is prompted
again, and "ready" lights when the enrollment is complete ("fault" when it is not). They are
used when their pins are free; while the motion service owns them, progress is on the
terminal only (logged once).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from appliance.speech.capture import from_16k, to_mono_16k
from appliance.speech.enrollment import (
    BACKGROUND_S,
    PAPER_COMMANDS,
    Step,
    TakeCheck,
    enrollment_script,
)
from appliance.speech.microphone import device_format

log = logging.getLogger(__name__)

SAMPLE_RATE_HZ = 16000
WINDOW_S = {"command": 3.5, "negative": 5.0, "background": BACKGROUND_S}
REASONS = ("empty", "too quiet", "clipped", "only noise", "too long", "too short",
           *(f"sounded like {i.replace('_', ' ')}" for i in PAPER_COMMANDS))
INTRO = "intro"
DONE = "done"


class HeadsetUnavailable(RuntimeError):
    """No headset, or no rendered prompts: one line."""


def prompt_key(text: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in text.lower()).strip("_")


def enrollment_phrases(wake_word: str = "robot") -> dict[str, str]:
    """Every prompt the session can play: key -> phrase."""
    phrases = {INTRO: "voice enrollment. after each beep, say the words you hear.",
               "background": "now please stay quiet for ten seconds.",
               DONE: "thank you. enrollment is complete."}
    for step in enrollment_script(10, wake_word):
        if step.kind != "background":
            phrases[f"say_{prompt_key(step.text)}"] = f"say: {step.text}"
    for reason in REASONS:
        phrases[f"again_{prompt_key(reason)}"] = f"again, please. {reason}."
    return phrases


def render_enrollment_prompts(out_dir: Path, espeak_voice: str = "en-us",
                              speed_wpm: int = 160) -> dict:
    """``make prompts``: the enrollment prompts, rendered like the feedback prompts."""
    from appliance.feedback.prompt_list import PromptLanguage
    from appliance.feedback.prompt_render import render_language

    lang = PromptLanguage("enroll", espeak_voice, speed_wpm,
                          MappingProxyType(enrollment_phrases()))
    return render_language(lang, out_dir)


@dataclass(frozen=True)
class EnrollmentPrompts:
    sounds: dict[str, np.ndarray]

    @classmethod
    def load(cls, folder: Path) -> EnrollmentPrompts:
        from appliance.feedback.prompt_bank import PromptError, _read_pcm16
        from appliance.feedback.prompt_render import MANIFEST, sha256_of

        try:
            manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
            entries = manifest["prompts"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise HeadsetUnavailable(f"enrollment prompts in {folder} unusable ({exc}); run "
                                     "`make prompts`") from None
        sounds = {}
        for key, phrase in enrollment_phrases().items():
            entry = entries.get(key) if isinstance(entries, dict) else None
            if not isinstance(entry, dict) or entry.get("phrase") != phrase:
                raise HeadsetUnavailable(f"enrollment prompt {key!r} missing or out of date in "
                                         f"{folder}; run `make prompts`")
            path = folder / str(entry.get("file"))
            try:
                if sha256_of(path) != entry.get("sha256"):
                    raise HeadsetUnavailable(f"{path}: does not match its sha256")
                sounds[key], _ = _read_pcm16(path)
            except (OSError, PromptError) as exc:
                raise HeadsetUnavailable(str(exc)) from None
        beep = folder / "wake.wav"
        try:
            sounds["beep"], _ = _read_pcm16(beep)
        except PromptError as exc:
            raise HeadsetUnavailable(str(exc)) from None
        return cls(sounds)


class HeadsetTakes:
    """Prompt, beep, record a fixed window: one take per call."""

    def __init__(self, prompts: EnrollmentPrompts, backend: Any, device: str | int | None
                 ) -> None:
        self.prompts = prompts
        self.sd = backend
        self.device = device if device not in ("", None) else None
        self._intro = False
        self._formats: dict[str, tuple[int, int]] = {}

    def _format(self, kind: str) -> tuple[int, int]:
        """The headset's (rate, channels) for ``kind``, asked once per session: the fallback
        is logged once, not at every prompt and take."""
        if kind not in self._formats:
            self._formats[kind] = device_format(self.sd, self.device, str(self.device or ""),
                                                kind)
        return self._formats[kind]

    @classmethod
    def open(cls, config_path: str | None, device: str | None,
             prompts_dir: Path | None = None) -> HeadsetTakes:
        from appliance.feedback.prompt_render import PACKAGED_PROMPTS_DIR
        from appliance.speech.config import load_speech_config

        prompts = EnrollmentPrompts.load(prompts_dir or PACKAGED_PROMPTS_DIR / "en" / "enroll")
        try:
            import sounddevice
        except (ImportError, OSError) as exc:
            raise HeadsetUnavailable(f"no audio: sounddevice/PortAudio unavailable ({exc})"
                                     ) from None
        name = device if device is not None else load_speech_config(config_path).input_device
        return cls(prompts, sounddevice, name or None)

    def _play(self, key: str) -> None:
        rate, channels = self._format("output")
        sound = self.prompts.sounds[key]
        if (rate, channels) != (SAMPLE_RATE_HZ, 1):
            sound = from_16k(sound, rate, channels)
        self.sd.play(sound.astype(np.float32) / 32768.0, rate, device=self.device)
        self.sd.wait()

    def record(self, step: Step, attempt: int, reason: str) -> np.ndarray | None:
        try:
            if not self._intro:
                self._play(INTRO)
                self._intro = True
            if reason:
                key = f"again_{prompt_key(reason)}"
                if key in self.prompts.sounds:
                    self._play(key)
            self._play("background" if step.kind == "background"
                       else f"say_{prompt_key(step.text)}")
            self._play("beep")
            rate, channels = self._format("input")
            frames = int(WINDOW_S[step.kind] * rate)
            data = self.sd.rec(frames, samplerate=rate, channels=channels, dtype="int16",
                               device=self.device)
            self.sd.wait()
        except Exception as exc:  # PortAudioError and friends: the headset went away
            raise HeadsetUnavailable(f"the headset failed during take {step.key} ({exc}); "
                                     "nothing was changed") from None
        return to_mono_16k(np.asarray(data, dtype=np.int16).reshape(-1, channels), rate)

    def finish(self) -> None:
        try:
            self._play(DONE)
        except Exception as exc:  # the session's result is what matters now
            log.warning("enroll: could not play the closing prompt: %s", exc)


class LedProgress:
    """The session on the panel's LEDs (see the module docstring)."""

    def __init__(self, leds: Any) -> None:
        self.leds = leds

    def step(self, k: int, n: int, step: Step, attempt: int) -> None:
        from appliance.panel.status_leds import PanelStatus

        self.leds.show(PanelStatus(walking=True))

    def result(self, step: Step, check: TakeCheck) -> None:
        from appliance.panel.status_leds import PanelStatus

        self.leds.show(PanelStatus())
        if check.ok:
            self.leds.command_accepted()
        else:
            self.leds.command_refused()

    def done(self, ok: bool) -> None:
        from appliance.panel.status_leds import PanelStatus

        self.leds.show(PanelStatus(ready=ok, fault=not ok))


def open_led_progress(config_path: str | None) -> LedProgress | None:
    """The LEDs, or None (logged once) when there are none or the motion service has them."""
    from gpiozero.exc import GPIOZeroError

    from appliance.panel.config import load_gpio_config
    from appliance.panel.pin_factory import PanelUnavailable, ensure_pin_factory
    from appliance.panel.status_leds import StatusLeds

    cfg = load_gpio_config(config_path)
    if not cfg.enabled:
        return None
    try:
        ensure_pin_factory()
        return LedProgress(StatusLeds(cfg))
    except (PanelUnavailable, GPIOZeroError, OSError) as exc:  # no GPIO, or pins owned
        log.warning("enroll: LEDs unavailable (%s): progress on the terminal only",
                    str(exc).split(" [")[0])
        return None


def main(argv: list[str] | None = None) -> int:
    """``make prompts`` renders the enrollment prompts with this."""
    import argparse

    from appliance.feedback.prompt_render import PACKAGED_PROMPTS_DIR

    ap = argparse.ArgumentParser(description="Render the enrollment prompts to WAV.")
    ap.add_argument("--out", type=Path, default=PACKAGED_PROMPTS_DIR / "en" / "enroll")
    args = ap.parse_args(argv)
    manifest = render_enrollment_prompts(args.out)
    total = sum(e["duration_s"] for e in manifest["prompts"].values())
    print(f"enrollment prompts: {len(manifest['prompts'])} files, {total:.1f} s in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
