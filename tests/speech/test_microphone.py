"""The microphone source against a scripted PortAudio backend (no audio hardware here)."""

import numpy as np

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
