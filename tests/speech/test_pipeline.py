"""The whole pipeline with the real PocketSphinx model, RNNoise and the shipped NLU."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from speech_helpers import DEMO_DIR, events_for

from appliance.speech.capture import read_wav, to_mono_16k
from appliance.speech.events import JsonlPublisher
from appliance.speech.pipeline import SpeechPipeline

DEMO = {
    "01_sit.wav": "sit", "02_stand.wav": "stand", "03_walk.wav": "walk",
    "04_speed_up.wav": "speed_up", "05_slow_down.wav": "slow_down", "06_stop.wav": "stop",
    "07_sit.wav": "sit",
}


@pytest.mark.parametrize(("name", "intent"), sorted(DEMO.items()))
def test_demo_wavs_decode_to_their_intent(pipeline, name, intent):
    events = events_for(pipeline, read_wav(DEMO_DIR / name))
    assert [e.intent for e in events if e.intent] == [intent]
    event = next(e for e in events if e.intent)
    assert event.wake_word and event.engine == "pocketsphinx"
    assert "robot" not in event.command_text.split()
    assert 0.0 < event.confidence <= 1.0
    assert event.timings.audio_start_s < event.timings.audio_end_s <= event.timings.decided_at_s


def test_other_rate_and_channels_decode_the_same(pipeline):
    import soxr

    x = read_wav(DEMO_DIR / "06_stop.wav").astype(np.float32)
    x44 = soxr.resample(x, 16000, 44100)
    stereo = np.stack([x44, x44 * 0.5], axis=1)
    back = to_mono_16k(stereo, 44100)
    assert [e.intent for e in events_for(pipeline, back) if e.intent] == ["stop"]


@pytest.mark.parametrize("text", ["stop", "sit down", "walk forward", "hello",
                                  "slow and steady", "stand by me"])
def test_speech_without_the_wake_word_never_yields_an_intent(pipeline, tts, text):
    events = events_for(pipeline, tts(text))
    assert all(e.intent is None for e in events), [(e.text, e.intent) for e in events]


@pytest.mark.parametrize(("text", "voice"), [("slow down, robot", "awb"),
                                             ("walk forward, robot", "slt")])
def test_wake_word_after_the_command_yields_no_intent(pipeline, tts, text, voice):
    """The grammar decoder must put "robot" first, so it puts it on the command's sound
    ("robot move okay"), while the spotter hears the real "robot" at the end. Both fired
    ("walk", "stand") before the two decoders had to agree on where the wake word is."""
    events = events_for(pipeline, tts(text, voice))
    assert all(e.intent is None for e in events), [(e.text, e.intent) for e in events]


def test_spans_agree_needs_half_of_the_shorter_span():
    from appliance.speech.engine_pocketsphinx import spans_agree

    assert spans_agree((76, 124), (77, 122))
    assert spans_agree((10, 20), (15, 40))  # 6 of 11 frames
    assert not spans_agree((27, 77), (178, 208))
    assert not spans_agree((10, 20), (17, 40))  # 4 of 11 frames


def _with_denoise(pipeline, **changes):
    import dataclasses

    cfg = pipeline.config.replace(
        denoise=dataclasses.replace(pipeline.config.denoise, **changes))
    return SpeechPipeline(cfg, pipeline.recognizer, pipeline.vocab, pipeline.intent_parser)


def test_recogniser_hears_raw_audio_only_when_the_utterance_is_far_above_the_noise(pipeline):
    speech = read_wav(DEMO_DIR / "06_stop.wav").astype(np.float64)
    rng = np.random.default_rng(3)
    noise = rng.normal(0.0, 1.0, len(speech))
    loud = np.abs(speech).max()
    switching = _with_denoise(pipeline, enabled=True, raw_min_snr_db=30.0)
    quiet_room = np.clip(speech + noise * loud * 1e-3, -32768, 32767)  # ~60 dB below peak
    noisy_room = np.clip(speech + noise * loud * 0.05, -32768, 32767)  # ~26 dB below peak
    assert {e.heard for e in events_for(switching, quiet_room)} == {"raw"}
    assert {e.heard for e in events_for(switching, noisy_room)} == {"denoised"}
    always_denoised = _with_denoise(pipeline, enabled=True, raw_min_snr_db=0.0)
    assert {e.heard for e in events_for(always_denoised, quiet_room)} == {"denoised"}
    never_denoised = _with_denoise(pipeline, enabled=False)
    assert {e.heard for e in events_for(never_denoised, noisy_room)} == {"raw"}
    fired = [e.intent for e in events_for(switching, quiet_room) if e.intent]
    assert fired == ["stop"]


def _bad_inputs() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    n = 3 * 16000
    t = np.arange(n) / 16000
    return {
        "silence": np.zeros(n),
        "dc_offset": np.full(n, 12000.0),
        "white_noise": rng.normal(0, 8000, n),
        "clipped_noise": np.clip(rng.normal(0, 30000, n), -32768, 32767),
        "clipped_square": 32767 * np.sign(np.sin(2 * np.pi * 220 * t)),
        "full_scale_alternating": 32767 * (-1.0) ** np.arange(n),
    }


@pytest.mark.parametrize("name", sorted(_bad_inputs()))
def test_bad_input_gives_no_intent_and_no_crash(pipeline, name):
    x = np.clip(_bad_inputs()[name], -32768, 32767).astype(np.int16)
    assert all(e.intent is None for e in events_for(pipeline, x))


def test_clipped_command_is_never_a_wrong_intent(pipeline):
    x = read_wav(DEMO_DIR / "02_stand.wav").astype(np.float32) * 12
    x = np.clip(x, -32768, 32767).astype(np.int16)
    assert [e.intent for e in events_for(pipeline, x) if e.intent] in ([], ["stand"])


def test_dc_offset_on_a_command(pipeline):
    x = read_wav(DEMO_DIR / "04_speed_up.wav").astype(np.int32) + 6000
    x = np.clip(x, -32768, 32767).astype(np.int16)
    assert [e.intent for e in events_for(pipeline, x) if e.intent] in ([], ["speed_up"])


def test_another_wake_word(pipeline):
    other = SpeechPipeline(pipeline.config.replace(wake_word="computer"), pipeline.recognizer,
                           pipeline.vocab, pipeline.intent_parser)
    # The decoder still knows "robot" (its grammar), but the gate now wants "computer".
    assert all(e.intent is None for e in events_for(other, read_wav(DEMO_DIR / "06_stop.wav")))


def test_run_publishes_jsonl(pipeline):
    from appliance.speech.capture import WavFileSource

    out = io.StringIO()
    pipeline.reset()
    n = pipeline.run(WavFileSource(DEMO_DIR / "03_walk.wav"), JsonlPublisher(out))
    lines = [json.loads(line) for line in out.getvalue().splitlines()]
    assert n == len(lines) >= 1
    fired = [r for r in lines if r["intent"]]
    assert fired[0]["intent"] == "walk"
    assert set(fired[0]) >= {"text", "intent", "confidence", "engine", "timings"}


def test_rtf_is_reported(pipeline):
    events_for(pipeline, read_wav(DEMO_DIR / "01_sit.wav"))
    stats = pipeline.stats()
    assert stats.audio_s > 1.0 and stats.rtf > 0.0


def test_reset_makes_repeated_files_decode_identically(pipeline, tts):
    """Each evaluation file is an independent trial: the front end's state from the previous
    file must not change the next result (at half full scale these once alternated between
    "robot sit down" and "the")."""

    def half_scale(x):
        return (x.astype(np.float64) * (0.5 * 32767 / np.abs(x).max())).astype(np.int16)

    for text in ("robot speed up", "robot sit down"):
        x = half_scale(tts(text, "slt"))
        runs = [[(e.text, e.intent, e.word_confidences) for e in events_for(pipeline, x)]
                for _ in range(3)]
        assert runs[1] == runs[0] and runs[2] == runs[0], runs


_KNIFE_EDGE = """
import dataclasses, json, sys
from appliance.speech.events import ListPublisher
from appliance.speech.capture import WavFileSource
from appliance.speech.pipeline import SpeechPipeline
from appliance.speech.engines import create_recognizer
base = SpeechPipeline.from_config(engine="pocketsphinx")
out = {}
for tail in (0.0, 0.2):
    ps = dataclasses.replace(base.config.pocketsphinx, retry_tail_s=tail)
    cfg = base.config.replace(pocketsphinx=ps, denoise=dataclasses.replace(
        base.config.denoise, raw_min_snr_db=0.0))  # always the denoised audio
    rec = create_recognizer("pocketsphinx", base.vocab, pocketsphinx=ps)
    pipe = SpeechPipeline(cfg, rec, base.vocab, base.intent_parser)
    sink = ListPublisher()
    pipe.run(WavFileSource(sys.argv[1]), sink)
    out[str(tail)] = [e.intent for e in sink.events]
    out[f"retries {tail}"] = rec.retries
print(json.dumps(out))
"""


def test_a_grammar_search_ending_inside_the_last_word_gets_a_second_pass():
    """soxr's scalar resampler (``SOXR_USE_SIMD=0``: what a CPU without AVX-512 runs, like
    the HIL VM's) changes the denoised "robot sit down" in its last bits, and the grammar
    search then ends inside "down" with no result at all; the second pass with the trailing
    pause recovers it. Without the second pass the same input gives nothing on this machine
    (x86_64 with FMA); it must never give a different command."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, SOXR_USE_SIMD="0")
    run = subprocess.run([sys.executable, "-c", _KNIFE_EDGE, str(DEMO_DIR / "07_sit.wav")],
                         env=env, capture_output=True, text=True, check=True, timeout=300)
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["0.2"] == ["sit"]
    # Without the second pass: nothing here (the knife edge), never another command. Whether
    # the edge shows can depend on the CPU's libm variants, so both outcomes are allowed.
    assert result["0.0"] in ([None], ["sit"]), result
    if result["0.0"] == [None]:
        assert result["retries 0.2"] >= 1, "recovered without the second pass?"
    assert result["retries 0.0"] == 0


@pytest.mark.parametrize("chunk", [80, 100, 320, 1000])
def test_any_chunking_of_the_audio_decodes_the_same(pipeline, chunk):
    x = read_wav(DEMO_DIR / "06_stop.wav")
    want = [e.intent for e in events_for(pipeline, x)]
    pipeline.reset()
    chunks = [np.zeros(0, np.int16)] * 3 + [x[i:i + chunk] for i in range(0, len(x), chunk)]
    got = [e.intent for e in pipeline.process(chunks)]
    assert got == want == ["stop"]


def test_stereo_frames_are_refused_not_decoded_and_do_not_crash(pipeline, caplog):
    x = read_wav(DEMO_DIR / "06_stop.wav")
    pipeline.reset()
    frames = [np.stack((x[i:i + 160], x[i:i + 160]), axis=1) for i in range(0, len(x), 160)]
    with caplog.at_level("WARNING", logger="appliance.speech.pipeline"):
        assert list(pipeline.process(frames)) == []
    assert caplog.text.count("mono expected") == 1


def test_no_second_pass_for_an_utterance_cut_mid_word(pipeline):
    """The end of a file that stops mid-command is speech, not pause: repeating it would make
    the decoder hear words twice ("robot stand now now" from a cut "robot stand up")."""
    x = read_wav(DEMO_DIR / "02_stand.wav")
    before = pipeline.recognizer.retries
    events = events_for(pipeline, x[: int(len(x) * 0.66)])
    assert [e.intent for e in events if e.intent] == []
    assert pipeline.recognizer.retries == before


def test_a_second_pass_may_only_confirm_the_first_pass_words(pipeline):
    """The second pass lets the search leave the word it was inside; one that adds or changes
    words is refused ("hello, how are you" had the partial "robot now reduce" and became
    "robot now reduce speed": a false activation without the wake word)."""
    from appliance.speech.capture import split_frames

    rec = pipeline.recognizer
    rec.reset()
    rec.start()
    for frame in split_frames(read_wav(DEMO_DIR / "07_sit.wav")):
        rec.feed(frame)
    rec._decoder.end_utt()
    if rec._spotter is not None:
        rec._spotter.end_utt()
    rec._in_utt = False  # both decoders are out of the utterance: the shared pipeline goes on
    heard = rec._decoder.hyp().hypstr.split()
    assert heard[-2:] == ["sit", "down"]
    assert rec._redecode_with_tail(0.1, heard) is True
    assert rec._redecode_with_tail(0.1, heard[:-1]) is False, "a word was added"
    assert rec._redecode_with_tail(0.1, ["robot", "stand"]) is False
    rec.reset()
