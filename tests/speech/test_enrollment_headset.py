"""The live enrollment's parts: the shipped prompts, the headset source (a fake sounddevice
playing back real WAV audio: there is no audio device here), and the LEDs on gpiozero's
MockFactory."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from appliance.feedback.prompt_render import PACKAGED_PROMPTS_DIR
from appliance.speech.enrollment import enrollment_script, run_session
from appliance.speech.enrollment_headset import (
    EnrollmentPrompts,
    HeadsetTakes,
    HeadsetUnavailable,
    LedProgress,
    enrollment_phrases,
)

ENROLL_DIR = PACKAGED_PROMPTS_DIR / "en" / "enroll"


def test_shipped_prompts_are_the_script_rendered():
    manifest = json.loads((ENROLL_DIR / "manifest.json").read_text())
    phrases = {k: v["phrase"] for k, v in manifest["prompts"].items() if k != "wake"}
    assert phrases == enrollment_phrases()  # `make prompts` after changing the script
    prompts = EnrollmentPrompts.load(ENROLL_DIR)
    assert {"beep", "intro", "done", "background"} <= set(prompts.sounds)


def test_an_altered_prompt_file_is_refused(tmp_path):
    import shutil

    shutil.copytree(ENROLL_DIR, tmp_path / "enroll")
    (tmp_path / "enroll" / "intro.wav").write_bytes(b"RIFF0000")
    with pytest.raises(HeadsetUnavailable, match="sha256"):
        EnrollmentPrompts.load(tmp_path / "enroll")


class FakeSoundDevice:
    """Records what was played; ``rec`` returns the next scripted take (int16 column)."""

    rate_hz = 16000
    channels = 1

    def __init__(self, takes: list[np.ndarray]) -> None:
        self.takes = takes
        self.played: list[int] = []
        self.played_sounds: list[np.ndarray] = []

    def play(self, data, samplerate, device=None):
        assert samplerate == self.rate_hz and data.dtype == np.float32
        assert data.shape[1:] == (() if self.channels == 1 else (self.channels,))
        self.played.append(len(data))
        self.played_sounds.append(data)

    def rec(self, frames, samplerate, channels, dtype, device=None):
        assert channels == 1 and dtype == "int16"
        x = self.takes.pop(0) if self.takes else np.zeros(frames, np.int16)
        out = np.zeros((frames, 1), np.int16)
        out[: min(frames, len(x)), 0] = x[:frames]
        return out

    def wait(self):
        pass

    def check_input_settings(self, **kwargs):
        pass  # 16 kHz mono is taken

    def check_output_settings(self, **kwargs):
        pass


class StereoOnlyFakeSoundDevice(FakeSoundDevice):
    """A headset that records and plays only at 48 kHz in stereo: 16 kHz mono is refused."""

    rate_hz = 48000
    channels = 2

    def check_input_settings(self, **kwargs):
        raise OSError("Invalid sample rate [PaErrorCode -9997]")

    check_output_settings = check_input_settings

    def query_devices(self, device=None, kind=None):
        return {"name": "USB PnP", "max_input_channels": 2, "max_output_channels": 2,
                "default_samplerate": 48000.0}

    def rec(self, frames, samplerate, channels, dtype, device=None):
        assert samplerate == 48000 and channels == 2 and dtype == "int16"
        x = self.takes.pop(0) if self.takes else np.zeros(frames // 3, np.int16)
        up = np.interp(np.arange(frames) / 3.0, np.arange(len(x)), x.astype(float))
        return np.round(np.stack([up, up], axis=1)).astype(np.int16)


def test_a_take_from_a_headset_that_refuses_16_khz_mono_is_resampled(espeak, caplog):
    caplog.set_level(logging.INFO, logger="appliance.speech.microphone")
    steps = enrollment_script(1)[:2]
    background = np.random.default_rng(0).normal(0, 20, 160000).astype(np.int16)
    speech = espeak("robot, keep moving", "en-us+m5")
    sd = StereoOnlyFakeSoundDevice([background, speech])
    session = run_session(steps, HeadsetTakes(EnrollmentPrompts.load(ENROLL_DIR), sd, None),
                          [])
    assert [t.key for t in session.takes] == [steps[1].key] and not session.refused
    take = session.takes[0].samples
    assert take.dtype == np.int16 and len(take) == int(3.5 * 16000)
    n = min(len(speech), len(take)) - 2
    assert np.corrcoef(take[:n].astype(float), speech[:n].astype(float))[0, 1] > 0.95
    # The prompts were played too, at the headset's 48 kHz on both channels: the intro is
    # the shipped 16 kHz intro, three times as many samples, the same sound.
    intro = EnrollmentPrompts.load(ENROLL_DIR).sounds["intro"]
    played = sd.played_sounds[0]
    assert abs(len(played) - 3 * len(intro)) <= 3
    assert np.array_equal(played[:, 0], played[:, 1])
    down = (played[::3, 0] * 32768.0)[: len(intro)]
    assert np.corrcoef(down, intro[: len(down)].astype(float))[0, 1] > 0.99
    # Asked once per direction for the session, not at every prompt and take.
    refused = [r.getMessage() for r in caplog.records if "mono refused" in r.getMessage()]
    assert len(refused) == 2 and sum("headset output" in m for m in refused) == 1


def test_headset_session_prompts_beeps_records_and_reprompts(espeak):
    steps = enrollment_script(1)[:3]
    speech = espeak("robot, keep moving", "en-us+m5")
    quiet = np.zeros(16000, np.int16)
    background = np.random.default_rng(0).normal(0, 20, 160000).astype(np.int16)
    sd = FakeSoundDevice([background, quiet, speech, espeak("robot, stand up", "en-us+m5")])
    source = HeadsetTakes(EnrollmentPrompts.load(ENROLL_DIR), sd, None)
    session = run_session(steps, source, [])
    assert [t.key for t in session.takes] == [s.key for s in steps[1:]]
    assert session.refused == [(steps[1].key, "too quiet")]
    prompts = source.prompts.sounds
    # intro, background prompt, beep; the command prompt and beep; "again: too quiet",
    # the prompt and beep again; the next prompt and beep.
    assert sd.played[:3] == [len(prompts["intro"]), len(prompts["background"]),
                             len(prompts["beep"])]
    assert len(prompts["again_too_quiet"]) in sd.played


def test_a_headset_that_fails_ends_the_session_with_one_line(tmp_path, capsys):
    class Broken(FakeSoundDevice):
        def rec(self, *a, **k):
            raise OSError("PortAudio: device unavailable")

    source = HeadsetTakes(EnrollmentPrompts.load(ENROLL_DIR), Broken([]), None)
    with pytest.raises(HeadsetUnavailable, match=r"during take background .*PortAudio"):
        run_session(enrollment_script(1)[:2], source, [])
    # Through the command line (no audio device on this machine at all): exit 2, one line.
    from appliance.cli import main

    config = tmp_path / "exovoice.toml"
    config.write_text(f'[speech]\nprofiles_dir = "{tmp_path / "w"}"\n')
    assert main(["enroll", "--wearer", "anna", "--config", str(config), "--no-leds"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("exovoice enroll: error:") and "Traceback" not in err
    assert not (tmp_path / "w" / "anna").exists()


def test_led_progress_on_mock_pins():
    from gpiozero import Device
    from gpiozero.pins.mock import MockFactory

    from appliance.panel.config import GpioConfig
    from appliance.panel.status_leds import StatusLeds
    from appliance.speech.enrollment import TakeCheck

    old = Device.pin_factory
    Device.pin_factory = MockFactory()
    try:
        cfg = GpioConfig()
        leds = StatusLeds(cfg)
        progress = LedProgress(leds)
        step = enrollment_script(1)[1]
        progress.step(2, 5, step, 1)
        assert leds.status.walking  # recording: the walking LED blinks
        progress.result(step, TakeCheck(False, "too quiet"))
        assert not leds.status.walking
        progress.done(True)
        assert leds.leds["ready"].value == 1 and not leds.status.fault
        leds.close()
    finally:
        Device.pin_factory = old


def test_leds_are_used_when_free_and_skipped_with_one_warning_when_not(caplog):
    import logging

    from gpiozero import Device
    from gpiozero.pins.mock import MockFactory

    from appliance.speech.enrollment_headset import open_led_progress

    old = Device.pin_factory
    try:
        Device.pin_factory = MockFactory()
        progress = open_led_progress(None)
        assert isinstance(progress, LedProgress)
        # The motion service holds the pins: claiming them again fails, with one warning.
        with caplog.at_level(logging.WARNING, logger="appliance.speech.enrollment_headset"):
            assert open_led_progress(None) is None
        assert [r.getMessage() for r in caplog.records][-1].startswith(
            "enroll: LEDs unavailable")
        progress.leds.close()
    finally:
        Device.pin_factory = old
