import io
import wave

import numpy as np
import pytest

from appliance.speech.capture import (
    FRAME_SAMPLES,
    AudioReadError,
    RawStreamSource,
    WavFileSource,
    read_wav,
    split_frames,
)


def _write(path, data: np.ndarray, rate: int, width: int = 2) -> None:
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1 if data.ndim == 1 else data.shape[1])
        w.setsampwidth(width)
        w.setframerate(rate)
        w.writeframes(data.tobytes())


def test_stereo_44k_is_mixed_down_and_resampled(tmp_path):
    t = np.arange(44100) / 44100
    tone = (8000 * np.sin(2 * np.pi * 440 * t)).astype("<i2")
    stereo = np.stack([tone, tone], axis=1)
    _write(tmp_path / "s.wav", stereo, 44100)
    x = read_wav(tmp_path / "s.wav")
    assert x.dtype == np.int16
    assert abs(len(x) - 16000) <= 2
    spectrum = np.abs(np.fft.rfft(x.astype(float)))
    assert abs(np.argmax(spectrum) * 16000 / len(x) - 440) < 3
    assert 7000 < np.abs(x).max() < 8500


def test_8bit_and_24bit_are_read(tmp_path):
    ramp = (np.arange(16000) % 200 - 100).astype(np.int32)
    _write(tmp_path / "u8.wav", (ramp + 128).astype(np.uint8), 16000, width=1)
    assert np.array_equal(read_wav(tmp_path / "u8.wav"), (ramp * 256).astype(np.int16))
    b24 = (ramp * 256 * 256).astype("<i4").view(np.uint8).reshape(-1, 4)[:, :3].copy()
    _write(tmp_path / "s24.wav", b24.reshape(-1), 16000, width=3)
    assert np.array_equal(read_wav(tmp_path / "s24.wav"), (ramp * 256).astype(np.int16))


@pytest.mark.parametrize("content", [b"", b"RIFF....WAVEjunk", b"\x00" * 100])
def test_unreadable_file_is_one_clear_error(tmp_path, content):
    p = tmp_path / "bad.wav"
    p.write_bytes(content)
    with pytest.raises(AudioReadError, match=r"bad\.wav"):
        WavFileSource(p)


def test_missing_file(tmp_path):
    with pytest.raises(AudioReadError, match="file not found"):
        read_wav(tmp_path / "nope.wav")


def test_frames_are_padded_not_lost():
    frames = list(split_frames(np.arange(FRAME_SAMPLES * 2 + 5, dtype=np.int16)))
    assert len(frames) == 3 and all(len(f) == FRAME_SAMPLES for f in frames)
    assert frames[2][4] == FRAME_SAMPLES * 2 + 4 and frames[2][5] == 0


class _Trickle(io.RawIOBase):
    """A pipe that delivers a few bytes at a time (odd sizes, as real pipes do)."""

    def __init__(self, data: bytes) -> None:
        self.data, self.pos = data, 0

    def readable(self) -> bool:
        return True

    def read(self, n: int = -1) -> bytes:
        chunk = self.data[self.pos : self.pos + 77]
        self.pos += len(chunk)
        return chunk


def test_raw_stream_reassembles_frames():
    x = (np.arange(FRAME_SAMPLES * 4) - 300).astype("<i2")
    frames = list(RawStreamSource(_Trickle(x.tobytes())).frames())  # type: ignore[arg-type]
    assert np.array_equal(np.concatenate(frames), x)
