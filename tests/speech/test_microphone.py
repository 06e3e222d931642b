"""The microphone source against a scripted PortAudio backend (no audio hardware here)."""

import numpy as np
import pytest

from appliance.speech.microphone import MicrophoneSource


class PortAudioError(Exception):
    pass


class ScriptedSoundDevice:
    """Plays the role of the sounddevice module: the headset vanishes after a few reads,
    stays missing for two reopen attempts, then comes back."""

    def __init__(self) -> None:
        self.opened = 0
        self.reads = 0

    def query_devices(self):
        return [{"name": "HDA Intel: built-in", "max_input_channels": 2},
                {"name": "Jabra EVOLVE 20 USB", "max_input_channels": 1}]

    def check_input_settings(self, **kwargs):
        pass  # 16 kHz mono is taken

    def InputStream(self, **kwargs):
        self.opened += 1
        if self.opened in (2, 3):
            raise PortAudioError("Error opening InputStream: device unavailable")
        assert kwargs["device"] == 1 and kwargs["samplerate"] == 16000
        dev = self

        class Stream:
            def start(self):
                pass

            def read(self, n):
                dev.reads += 1
                if dev.opened == 1 and dev.reads > 3:
                    raise PortAudioError("Input overflowed / device removed")
                return np.full((n, 1), dev.reads, np.int16), False

            def close(self):
                pass

        return Stream()


def test_unplugged_headset_is_retried_with_backoff(caplog):
    caplog.set_level("INFO", logger="appliance.speech.microphone")
    sd = ScriptedSoundDevice()
    sleeps: list[float] = []
    mic = MicrophoneSource("jabra", backend=sd, sleep=sleeps.append, backoff_initial_s=0.5)
    frames = []
    for frame in mic.frames():
        frames.append(frame)
        if len(frames) == 6:
            break
    assert [int(f[0]) for f in frames] == [1, 2, 3, 5, 6, 7]
    assert sleeps == [0.5, 1.0, 2.0]  # exponential backoff while it is gone
    assert mic.failures == 3
    # one line when it went, one when it came back: not one per retry
    errors = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert len(errors) == 2, errors
    assert errors[0].startswith("microphone jabra unavailable: Input overflowed")
    assert errors[1].startswith("microphone jabra unavailable: over after")


def test_unknown_device_name_is_logged_and_retried():
    sd = ScriptedSoundDevice()
    sleeps: list[float] = []
    mic = MicrophoneSource("no such headset", backend=sd, sleep=sleeps.append,
                           max_reopen_attempts=3, backoff_max_s=1.0)
    assert list(mic.frames()) == []
    assert sleeps == [0.5, 1.0, 1.0]


class StereoOnlyHeadset:
    """A headset that records only at its own rate in stereo, as PortAudio reports it: 16 kHz mono
    is refused by ``check_input_settings``. It plays a 440 Hz tone on both channels."""

    def __init__(self, rate: float = 48000.0) -> None:
        self.rate = rate
        self.opened: list[dict] = []
        self.t = 0

    def query_devices(self, device=None, kind=None):
        info = {"name": "USB PnP Sound Device", "max_input_channels": 2,
                "default_samplerate": self.rate}
        return info if kind == "input" else [info]

    def check_input_settings(self, **kwargs):
        if kwargs.get("samplerate") != self.rate or kwargs.get("channels") != 2:
            raise PortAudioError("Invalid sample rate [PaErrorCode -9997]")

    def InputStream(self, **kwargs):
        self.opened.append(kwargs)
        dev = self

        class Stream:
            def start(self):
                pass

            def read(self, n):
                t = (dev.t + np.arange(n)) / kwargs["samplerate"]
                dev.t += n
                tone = np.round(8000 * np.sin(2 * np.pi * 440 * t)).astype(np.int16)
                return np.stack([tone, tone], axis=1), False

            def close(self):
                pass

        return Stream()


@pytest.mark.parametrize(("rate", "block"), [(48000, 480), (44100, 441)])
def test_a_headset_that_refuses_16_khz_mono_is_recorded_at_its_rate_and_resampled(
        caplog, rate, block):
    caplog.set_level("INFO", logger="appliance.speech.microphone")
    sd = StereoOnlyHeadset(float(rate))
    mic = MicrophoneSource("usb", backend=sd, sleep=lambda s: None)
    frames = []
    for frame in mic.frames():
        frames.append(frame)
        if len(frames) == 100:  # 1 s
            break
    assert sd.opened[0]["samplerate"] == rate and sd.opened[0]["channels"] == 2
    assert sd.opened[0]["blocksize"] == block  # 10 ms
    assert all(f.dtype == np.int16 and f.shape == (160,) for f in frames)
    x = np.concatenate(frames[10:]).astype(float)  # past the resampler's start
    spectrum = np.abs(np.fft.rfft(x))
    assert abs(np.argmax(spectrum) * 16000 / len(x) - 440) < 3
    assert 7500 < np.abs(x).max() < 8500  # mixed down, not summed
    # continuous across frames: no step between the end of one and the start of the next
    assert np.abs(np.diff(x)).max() < 2 * np.pi * 440 / 16000 * 8000 * 1.1
    assert "16000 Hz mono refused" in caplog.text and f"{rate} Hz, 2 channel(s)" in caplog.text


def test_a_device_that_reports_no_usable_rate_is_retried_not_opened():
    sd = StereoOnlyHeadset(rate=float("nan"))
    sleeps: list[float] = []
    mic = MicrophoneSource("usb", backend=sd, sleep=sleeps.append, max_reopen_attempts=2)
    assert list(mic.frames()) == []
    assert sd.opened == [] and mic.failures == 3
