"""The headset's output edge with a fake PortAudio backend (there is no audio device here):
a headset without an earpiece is logged once and recognition is not affected."""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np
import pytest

from appliance.feedback.headset_output import ClockedOutput, SoundDeviceOutput, find_output_device
from appliance.feedback.player import PromptPlayer
from appliance.feedback.prompt_bank import load_prompt_bank
from appliance.feedback.prompt_list import load_prompt_list


class FakeStream:
    """Calls the callback like PortAudio does, from its own thread, every 10 ms."""

    def __init__(self, callback: Any, blocksize: int, channels: int = 1, **kwargs: Any
                 ) -> None:
        import threading

        self.callback, self.blocksize, self.channels = callback, blocksize, channels
        self.samplerate = kwargs.get("samplerate")
        self.active = True
        self.pulled: list[np.ndarray] = []
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while self.active:
            out = np.empty((self.blocksize, self.channels), dtype=np.int16)
            self.callback(out, self.blocksize, None, None)
            self.pulled.append(out.copy() if self.channels > 1 else out[:, 0].copy())
            time.sleep(0.01)

    def close(self) -> None:
        self.active = False


class FakeSd:
    def __init__(self, devices: list[dict], default_out: int = 0) -> None:
        self.devices = devices
        self.default = type("D", (), {"device": (0, default_out)})()
        self.streams: list[FakeStream] = []

    def query_devices(self, device: int | None = None, kind: str | None = None) -> Any:
        if kind is None:
            return self.devices
        return self.devices[self.default.device[1] if device is None else device]

    def check_output_settings(self, device: int | None = None, samplerate: float = 0,
                              channels: int = 1, **_: Any) -> None:
        info = self.query_devices(device, "output")
        if info.get("only", (samplerate, channels)) != (samplerate, channels):
            raise OSError("Invalid sample rate [PaErrorCode -9997]")

    def OutputStream(self, **kwargs: Any) -> FakeStream:
        stream = FakeStream(**kwargs)
        self.streams.append(stream)
        return stream


HEADSET = {"name": "Logitech USB Headset H600", "max_input_channels": 1,
           "max_output_channels": 2}
#: A headset opened by name as its hardware device, without ALSA's converting plug: it plays
#: only at 48 kHz in stereo.
STEREO_48K = {"name": "USB Audio Device", "max_input_channels": 1, "max_output_channels": 2,
              "default_samplerate": 48000.0, "only": (48000, 2)}
MIC_ONLY = {"name": "USB PnP Audio Device", "max_input_channels": 1, "max_output_channels": 0}


@pytest.fixture(scope="module")
def bank():  # type: ignore[no-untyped-def]
    return load_prompt_bank(load_prompt_list().language("en"))


def test_find_output_device_by_name_and_refuse_one_without_output() -> None:
    sd = FakeSd([MIC_ONLY, HEADSET])
    assert find_output_device(sd, "h600") == 1
    with pytest.raises(LookupError, match="no output channel"):
        find_output_device(sd, "pnp audio")
    with pytest.raises(LookupError, match="default device has no output"):
        find_output_device(FakeSd([MIC_ONLY]), "")


def test_plays_through_the_callback_stream(bank) -> None:  # type: ignore[no-untyped-def]
    sd = FakeSd([HEADSET])
    player = PromptPlayer(bank)
    out = SoundDeviceOutput(player, "H600", backend=sd).start()
    try:
        assert out.opened.wait(2.0)
        player.play("accepted.stop")
        deadline = time.monotonic() + 3.0
        sound = bank.sound("accepted.stop")
        while time.monotonic() < deadline:
            pulled = np.concatenate(sd.streams[0].pulled) if sd.streams[0].pulled else []
            if len(pulled) and np.count_nonzero(pulled) > 0.5 * np.count_nonzero(sound):
                break
            time.sleep(0.02)
        else:
            raise AssertionError("the prompt never reached the stream")
    finally:
        out.close()
    assert not sd.streams[0].active


def test_a_headset_that_plays_only_48_khz_stereo_gets_the_prompt_resampled(  # type: ignore[no-untyped-def]
        bank, caplog: pytest.LogCaptureFixture) -> None:
    sd = FakeSd([STEREO_48K])
    player = PromptPlayer(bank)
    with caplog.at_level(logging.INFO):
        out = SoundDeviceOutput(player, "USB Audio", backend=sd).start()
    sound = bank.sound("accepted.stop").astype(float)
    try:
        assert out.opened.wait(2.0)
        stream = sd.streams[0]
        assert (stream.samplerate, stream.channels, stream.blocksize) == (48000, 2, 480)
        player.play("accepted.stop")
        deadline = time.monotonic() + 3.0 + len(sound) / bank.rate_hz
        while time.monotonic() < deadline and not player.history:
            time.sleep(0.02)
        while time.monotonic() < deadline and player.sounding():
            time.sleep(0.02)
    finally:
        out.close()
    pulled = np.concatenate(stream.pulled)
    assert np.array_equal(pulled[:, 0], pulled[:, 1])
    # Back at 16 kHz, the prompt is in what the device played, whole and at its level.
    import soxr

    heard = soxr.resample(pulled[:, 0].astype(np.float32), 48000, 16000).astype(float)
    onset = int(np.flatnonzero(np.abs(heard) > 0.05 * np.abs(heard).max())[0])
    first = int(np.flatnonzero(np.abs(sound) > 0.05 * np.abs(sound).max())[0])

    def match(lag: int) -> float:
        part = heard[lag:lag + len(sound)]
        return float(np.corrcoef(part, sound)[0, 1]) if len(part) == len(sound) else -1.0

    start = max(range(onset - first - 40, onset - first + 40), key=match)
    assert match(start) > 0.99
    part = heard[start:start + len(sound)]
    assert abs(20 * np.log10(np.std(part) / np.std(sound))) < 0.5
    assert any("16000 Hz mono refused" in r.getMessage() and "48000 Hz, 2 channel" in
               r.getMessage() for r in caplog.records)


def test_headset_without_earpiece_is_logged_once(bank, caplog: pytest.LogCaptureFixture) -> None:  # type: ignore[no-untyped-def]
    import appliance.feedback.headset_output as ho

    sd = FakeSd([MIC_ONLY])
    player = PromptPlayer(bank)
    old = ho.REOPEN_PERIOD_S
    ho.REOPEN_PERIOD_S = 0.01  # retry fast: still one line, not one per attempt
    try:
        with caplog.at_level(logging.WARNING):
            out = SoundDeviceOutput(player, "pnp", backend=sd).start()
            time.sleep(0.3)
            player.play("accepted.walk")  # nobody pulls: play still returns at once
            out.close()
    finally:
        ho.REOPEN_PERIOD_S = old
    lines = [r.getMessage() for r in caplog.records if "headset output" in r.getMessage()]
    assert len(lines) == 1 and "no output channel" in lines[0] and "LEDs" in lines[0]
    assert not sd.streams


def test_clocked_output_keeps_real_time_and_records(bank) -> None:  # type: ignore[no-untyped-def]
    player = PromptPlayer(bank)
    out = ClockedOutput(player).start()
    player.play("wake")
    time.sleep(0.5)
    out.close()
    samples = out.samples()
    assert 0.3 * 16000 < len(samples) < 0.8 * 16000
    wake = bank.sound("wake")
    start = int(np.flatnonzero(samples)[0])
    assert np.array_equal(samples[start:start + len(wake) - 1][:100],
                          wake[np.flatnonzero(wake)[0]:][:100])
