"""The prompt player against a fake output stream that pulls like a PortAudio callback, with
the real rendered prompts."""

from __future__ import annotations

import numpy as np
import pytest

from appliance.feedback.player import PromptPlayer
from appliance.feedback.prompt_bank import load_prompt_bank
from appliance.feedback.prompt_list import load_prompt_list

BLOCK = 160  # 10 ms at 16 kHz


@pytest.fixture(scope="module")
def bank():  # type: ignore[no-untyped-def]
    return load_prompt_bank(load_prompt_list().language("en"))


def device_player(bank, **kw) -> PromptPlayer:  # type: ignore[no-untyped-def]
    """A player whose output edge is open (the fake stream below pulls it)."""
    player = PromptPlayer(bank, **kw)
    player.output_available = True
    return player


def pull(player: PromptPlayer, seconds: float) -> np.ndarray:
    blocks = []
    for _ in range(round(seconds * player.rate_hz / BLOCK)):
        buf = np.full(BLOCK, 12345, dtype=np.int16)  # the callback's buffer is not zeroed
        player.fill(buf)
        blocks.append(buf)
    return np.concatenate(blocks)


def test_plays_the_prompt_exactly_then_silence(bank) -> None:  # type: ignore[no-untyped-def]
    player = device_player(bank)
    assert not player.sounding()
    item = player.play("accepted.walk", decided_s=0.0)
    assert item is not None and player.sounding()
    out = pull(player, 2.0)
    sound = bank.sound("accepted.walk")
    assert np.array_equal(out[:len(sound)], sound)
    assert not out[len(sound):].any()
    assert item.first_sample_s is not None and item.device_sample == 0 and not item.cut


def test_echo_tail_counts_device_time(bank) -> None:  # type: ignore[no-untyped-def]
    player = device_player(bank, echo_tail_s=0.3)
    player.play("wake")
    n = len(bank.sound("wake"))
    pull(player, (n + 0.25 * 16000) / 16000)
    assert player.sounding()  # 0.25 s after the end: its echo may still be in the microphone
    pull(player, 0.1)
    assert not player.sounding()


def test_a_newer_decision_cuts_the_older_prompt_with_a_fade(bank) -> None:  # type: ignore[no-untyped-def]
    player = device_player(bank)
    first = player.play("accepted.walk")
    pull(player, 0.1)
    second = player.play("accepted.stop")
    out = pull(player, 2.0)
    assert first is not None and second is not None
    assert first.cut and not second.cut
    fade = out[:80].astype(float)  # 5 ms
    walk = bank.sound("accepted.walk")[1600:1680].astype(float)
    assert np.all(np.abs(fade) <= np.abs(walk) + 1)  # fading, never louder
    assert abs(fade[-1]) < 0.05 * max(1.0, float(np.abs(walk).max()))
    stop = bank.sound("accepted.stop")
    start = second.device_sample
    assert start is not None and start == 1600 + 80
    assert np.array_equal(out[start - 1600:start - 1600 + len(stop)], stop)


def test_safety_prompt_is_not_cut_by_an_ordinary_one(bank) -> None:  # type: ignore[no-untyped-def]
    player = device_player(bank)
    estop = player.play("safety.estop")
    pull(player, 0.1)
    refused = player.play("refused.estop")
    out = pull(player, 4.0)
    assert estop is not None and refused is not None
    assert not estop.cut and refused.device_sample == len(bank.sound("safety.estop"))
    assert np.array_equal(out[:len(bank.sound("safety.estop")) - 1600],
                          bank.sound("safety.estop")[1600:])


def test_cut_silences_everything(bank) -> None:  # type: ignore[no-untyped-def]
    player = device_player(bank, echo_tail_s=0.0)
    player.play("refused.posture_unknown")
    pull(player, 0.2)
    assert player.cut()
    out = pull(player, 1.0)
    assert not out[80:].any()
    assert not player.cut()  # nothing left to cut


def test_unknown_outcome_is_refused_not_raised(bank) -> None:  # type: ignore[no-untyped-def]
    player = device_player(bank)
    assert player.play("accepted.fly") is None
    assert not pull(player, 0.1).any()


def test_duck_lowers_the_prompt_by_20_db_until_released(bank) -> None:  # type: ignore[no-untyped-def]
    player = device_player(bank)
    player.play("refused.posture_unknown")
    pull(player, 0.2)
    player.duck(True)
    ducked = pull(player, 0.3).astype(float)
    player.duck(False)
    again = pull(player, 0.3).astype(float)
    sound = bank.sound("refused.posture_unknown").astype(float)
    assert np.allclose(ducked, np.rint(sound[3200:8000] * 0.1), atol=1)
    assert np.array_equal(again, sound[8000:12800])
    assert not player.history[0].cut


def test_the_pipeline_never_leaves_the_player_ducked(bank) -> None:  # type: ignore[no-untyped-def]
    """An utterance opened over a prompt ducks it; the end of the stream in mid-utterance, or
    a reset, ends the duck (a later prompt must not play 20 dB too quiet)."""
    from pathlib import Path

    from appliance.feedback.echo_path import EchoPath
    from appliance.speech.capture import read_wav, split_frames
    from appliance.speech.pipeline import SpeechPipeline

    demo = Path(__file__).resolve().parents[2] / "appliance" / "speech" / "data" / "demo"
    speech = read_wav(demo / "06_stop.wav")[:int(1.3 * 16000)]  # ends inside "stop"
    pipeline = SpeechPipeline.from_config(None)
    player = device_player(bank)
    calls: list[bool] = []
    duck = player.duck

    def recording_duck(on: bool) -> None:
        calls.append(on)
        duck(on)

    player.duck = recording_duck  # type: ignore[method-assign]
    pipeline.own_sound = player
    player.play("refused.posture_unknown")
    list(pipeline.process(EchoPath(player, -30.0).mix(split_frames(speech))))
    assert calls and calls[0] is True and calls[-1] is False
    assert player._duck_gain == 1.0
    recording_duck(True)
    pipeline._ducked = True
    pipeline.reset()
    assert player._duck_gain == 1.0 and calls[-1] is False
