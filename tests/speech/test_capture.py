import io
import warnings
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


def _tone_48k_stereo(level: float = 0.25) -> np.ndarray:
    t = np.arange(48000) / 48000
    tone = level * np.sin(2 * np.pi * 440 * t)
    return np.stack([tone, tone], axis=1)


@pytest.mark.parametrize(("subtype", "container", "tolerance"), [
    ("PCM_24", "WAVEX", 2),   # a recorder's 24-bit file: the extensible header
    ("PCM_16", "WAVEX", 2),   # 16-bit in the extensible header (sox, for more channels)
    ("FLOAT", "WAV", 2),      # IEEE float, as DAWs and some phones write
    ("DOUBLE", "WAVEX", 2),
    ("ULAW", "WAV", 400),     # telephone and dictation devices: 8-bit companded
    ("ALAW", "WAV", 400),
])
def test_wav_kinds_that_the_wave_module_refuses_are_read(tmp_path, subtype, container,
                                                         tolerance):
    """Python 3.11's ``wave`` reads only plain PCM; a therapist's recorder writes these."""
    import soundfile

    x = _tone_48k_stereo()
    soundfile.write(tmp_path / "plain.wav", x, 48000, subtype="PCM_16", format="WAV")
    soundfile.write(tmp_path / "other.wav", x, 48000, subtype=subtype, format=container)
    # what the fallback is for: refused by wave itself
    with pytest.raises(wave.Error), wave.open(str(tmp_path / "other.wav"), "rb"):
        pass
    plain, other = read_wav(tmp_path / "plain.wav"), read_wav(tmp_path / "other.wav")
    assert other.dtype == np.int16 and len(other) == len(plain)
    assert abs(len(other) - 16000) <= 2
    assert np.abs(other.astype(int) - plain.astype(int)).max() <= tolerance
    assert 7500 < np.abs(other).max() < 8800  # 0.25 of full scale, not rescaled


def test_float_samples_past_full_scale_are_clipped_not_wrapped(tmp_path):
    import soundfile

    soundfile.write(tmp_path / "loud.wav", _tone_48k_stereo(level=3.0), 48000,
                    subtype="FLOAT")
    x = read_wav(tmp_path / "loud.wav")
    assert x.max() == 32767 and x.min() == -32768
    # a wrapped sample would sit at the opposite rail right next to a full-scale one
    assert not np.any((x[:-1] == 32767) & (x[1:] < 0))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_float_samples_that_are_no_number_are_refused(tmp_path, bad):
    import soundfile

    x = _tone_48k_stereo()
    x[1000, 0] = bad
    soundfile.write(tmp_path / "nan.wav", x, 48000, subtype="FLOAT")
    with pytest.raises(AudioReadError, match=r"nan\.wav: samples that are not finite"):
        read_wav(tmp_path / "nan.wav")


def test_a_broken_extensible_or_float_file_is_one_clear_error(tmp_path):
    import soundfile

    soundfile.write(tmp_path / "x.wav", _tone_48k_stereo(), 48000, subtype="PCM_24",
                    format="WAVEX")
    good = (tmp_path / "x.wav").read_bytes()
    # the header cut inside the extensible fmt chunk, and the fmt chunk's fields zeroed
    (tmp_path / "cut.wav").write_bytes(good[:44])
    zeroed = bytearray(good)
    zeroed[22:40] = bytes(18)
    (tmp_path / "zeroed.wav").write_bytes(bytes(zeroed))
    for name in ("cut.wav", "zeroed.wav"):
        with pytest.raises(AudioReadError, match=name.replace(".", r"\.")):
            read_wav(tmp_path / name)


def test_other_containers_are_not_taken_for_wav(tmp_path):
    import soundfile

    soundfile.write(tmp_path / "take.wav", _tone_48k_stereo(), 48000, format="FLAC")
    with pytest.raises(AudioReadError, match=r"take\.wav: not a readable PCM WAV file"):
        read_wav(tmp_path / "take.wav")


def _wav_bytes(samples: np.ndarray, rate: int = 16000) -> bytes:
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(samples.astype("<i2").tobytes())
    return buf.getvalue()


def test_a_chunk_that_claims_more_than_the_file_is_one_clear_error(tmp_path):
    """wave raises a bare RuntimeError when a chunk before the data claims more bytes than
    the file has: that was a traceback, not a refusal."""
    good = _wav_bytes(np.zeros(1600, np.int16))
    fmt_end = 12 + 8 + 16  # RIFF header, then the fmt chunk
    bogus = good[:fmt_end] + b"LIST" + (10**6).to_bytes(4, "little") + b"INFO"
    (tmp_path / "list.wav").write_bytes(bogus)
    with pytest.raises(AudioReadError, match=r"list\.wav: not a readable PCM WAV file"):
        read_wav(tmp_path / "list.wav")


def test_a_file_cut_inside_a_sample_keeps_the_whole_samples(tmp_path):
    x = (np.arange(1600) - 800).astype(np.int16)
    (tmp_path / "cut.wav").write_bytes(_wav_bytes(x)[:-1])  # half of the last sample
    assert np.array_equal(read_wav(tmp_path / "cut.wav"), x[:-1])


def test_float_samples_far_past_full_scale_are_clipped_quietly(tmp_path):
    import soundfile

    x = np.full((4800, 1), 1e306)
    x[2400:] = -1e306  # a 10 Hz square wave far past full scale, which resampling keeps
    soundfile.write(tmp_path / "huge.wav", x, 48000, subtype="DOUBLE")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow on the way
        y = read_wav(tmp_path / "huge.wav")
    assert y.dtype == np.int16 and np.abs(y.astype(int)).max() >= 32000


def test_mutated_wav_files_are_read_or_refused_never_a_crash(tmp_path):
    """Every input is untrusted: byte flips and cuts in the headers of each kind read_wav
    takes give int16 samples or an AudioReadError, nothing else (the same harness found the
    three cases above)."""
    import random

    import soundfile

    t = np.arange(2400) / 48000
    tone = np.stack([0.25 * np.sin(2 * np.pi * 440 * t)] * 2, axis=1)
    seeds = []
    for subtype, container in (("PCM_16", "WAV"), ("PCM_U8", "WAV"), ("PCM_24", "WAVEX"),
                               ("FLOAT", "WAV"), ("ULAW", "WAV"), ("DOUBLE", "WAVEX")):
        soundfile.write(tmp_path / "seed.wav", tone, 48000, subtype=subtype, format=container)
        seeds.append((tmp_path / "seed.wav").read_bytes())
    rng = random.Random(7)
    read = refused = 0
    for _ in range(600):
        b = bytearray(rng.choice(seeds))
        for _ in range(rng.randint(1, 6)):
            b[rng.randrange(0, 80 if rng.random() < 0.8 else len(b))] = rng.randrange(256)
        if rng.random() < 0.2:
            b = b[: rng.randrange(len(b))]
        (tmp_path / "m.wav").write_bytes(bytes(b))
        try:
            y = read_wav(tmp_path / "m.wav")
        except AudioReadError:
            refused += 1
        else:
            assert y.dtype == np.int16 and y.ndim == 1
            read += 1
    assert read > 50 and refused > 50  # both kinds of outcome were exercised
