"""The recogniser never acts on the appliance's own prompts, and the wearer can still say
"robot, stop" over one: the real pipeline (PocketSphinx), the real prompts and the real
player, with the earpiece-to-microphone air replaced by a delay and a gain (echo_path)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from appliance.feedback.echo_path import EchoPath, background_pad, simulated_outcome
from appliance.feedback.player import PromptPlayer
from appliance.feedback.prompt_bank import load_prompt_bank
from appliance.feedback.prompt_list import load_prompt_list
from appliance.speech.capture import read_wav, split_frames
from appliance.speech.pipeline import SpeechPipeline

DEMO = Path(__file__).resolve().parents[2] / "appliance" / "speech" / "data" / "demo"
rng = np.random.default_rng(7)


@pytest.fixture(scope="module")
def pipeline() -> SpeechPipeline:
    return SpeechPipeline.from_config(None)


@pytest.fixture(scope="module")
def grammar_pipeline() -> SpeechPipeline:
    """PocketSphinx: its word times cut "robot" out of a recording (Whisper gives none), and
    it hears that "robot" alone as the wake word alone, which the armed-window test needs;
    Whisper writes that clip as "Robot, roll dot." and refuses it (docs/speech.md, known
    limits). The rule under test is the pipeline's, the same for every engine."""
    return SpeechPipeline.from_config(None, engine="pocketsphinx")


@pytest.fixture(scope="module")
def bank():  # type: ignore[no-untyped-def]
    return load_prompt_bank(load_prompt_list().language("en"), volume_db=-6.0)


def room(seconds: float) -> np.ndarray:
    """A quiet room at the microphone (about -60 dBFS), not digital silence."""
    return rng.normal(0, 30, int(seconds * 16000)).astype(np.int16)


def run(pipeline: SpeechPipeline, mic: np.ndarray, player: PromptPlayer | None,
        leak_db: float, answer: bool = True):  # type: ignore[no-untyped-def]
    pipeline.reset()
    pipeline.own_sound = player
    frames = split_frames(mic)
    if player is not None:
        frames = EchoPath(player, leak_db).mix(frames)
    events = []
    for event in pipeline.process(frames):
        events.append(event)
        if player is not None and answer:
            outcome = simulated_outcome(event)
            if outcome is not None:
                player.play(outcome)
    pipeline.own_sound = None
    return events


@pytest.mark.parametrize("leak_db", [-20.0, 0.0])
def test_walking_played_into_the_microphone_gives_no_intent(
        pipeline: SpeechPipeline, bank, leak_db: float) -> None:  # type: ignore[no-untyped-def]
    """"robot walk" -> the appliance answers "walking" into the microphone (at 0 dB: as loud
    as it is played, far worse than any headset); nothing but the walk fires."""
    walk = read_wav(DEMO / "03_walk.wav")
    mic = np.concatenate((room(0.3), walk, room(3.0)))
    player = PromptPlayer(bank)
    events = run(pipeline, mic, player, leak_db)
    assert [e.intent for e in events if e.intent] == ["walk"]
    played = [p.outcome for p in player.history]
    assert played == ["accepted.walk"] and player.history[0].first_sample_s is not None
    assert all(e.reason in ("own_prompt", "no_wake_word") for e in events if not e.intent)


@pytest.mark.parametrize("leak_db", [-20.0, 0.0])
def test_prompts_in_an_armed_window_do_not_become_commands(
        grammar_pipeline: SpeechPipeline, bank,  # type: ignore[no-untyped-def]
        leak_db: float) -> None:
    """"robot" alone arms the next utterance for 3 s; the appliance answers with its earcon
    and then (say, a late confirmation) "walking" into the microphone inside that window.

    At -20 dB no utterance opens. At 0 dB (as loud as played: no headset is that bad) one
    does, and the own-sound rule refuses it without touching the window; without the rule
    that utterance is taken as the command of the armed window (here decoded as no command,
    but the window is spent on the appliance's own voice).
    """
    recording = read_wav(DEMO / "06_stop.wav")
    pipeline = grammar_pipeline
    robot = recording[:_wake_word_end(pipeline, recording)]
    mic = np.concatenate((room(0.3), robot, room(3.0)))

    def scenario(gated: bool):  # type: ignore[no-untyped-def]
        player = PromptPlayer(bank)
        pipeline.reset()
        pipeline.own_sound = player if gated else None
        events = []
        for event in pipeline.process(EchoPath(player, leak_db).mix(split_frames(mic))):
            events.append(event)
            if event.reason == "wake_word_only":
                player.play("wake")
                player.play("accepted.walk")
        pipeline.own_sound = None
        return events

    gated = scenario(True)
    assert gated[0].reason == "wake_word_only"
    assert not [e.intent for e in gated if e.intent]
    if leak_db <= -20.0:
        assert len(gated) == 1, [(e.text, e.reason) for e in gated]
    assert all(e.reason == "own_prompt" and not e.wake_word for e in gated[1:])
    if leak_db == 0.0:
        ungated = scenario(False)
        assert ungated[0].reason == "wake_word_only"
        assert len(ungated) >= 2 and ungated[1].wake_word, [(e.text, e.reason)
                                                            for e in ungated]


def _wake_word_end(pipeline: SpeechPipeline, samples: np.ndarray) -> int:
    """Samples up to the end of "robot" in a "robot stop" recording (from the decoder's own
    word times), so the test has a real "robot" said alone."""
    pipeline.reset()
    words = None
    rec = pipeline.recognizer
    rec.start()
    for f in split_frames(samples):
        rec.feed(f)
    words = rec.finish().words
    robot = [w for w in words if w.text == "robot"]
    assert robot, words
    end_s = getattr(robot[0], "end_s", None)
    if end_s is None:
        pytest.skip("the engine gives no word times")
    return int(end_s * 16000)


@pytest.mark.parametrize("leak_db", [-30.0, -20.0])
def test_robot_stop_over_a_prompt_stops_and_cuts_the_prompt(
        pipeline: SpeechPipeline, bank, leak_db: float) -> None:  # type: ignore[no-untyped-def]
    stop = read_wav(DEMO / "06_stop.wav")
    mic = np.concatenate((room(0.2), stop, room(1.5)))
    player = PromptPlayer(bank)
    player.output_available = True
    player.play("refused.posture_unknown")  # the longest prompt, playing as the wearer speaks
    events = run(pipeline, mic, player, leak_db, answer=False)
    assert [e.intent for e in events if e.intent] == ["stop"], [
        (e.text, e.reason) for e in events]
    prompt = player.history[0]
    assert prompt.cut and not prompt.dropped  # cut short by the wake word


def test_no_output_device_plays_nothing_and_does_not_gate(bank) -> None:  # type: ignore[no-untyped-def]
    player = PromptPlayer(bank)  # no output edge has opened a device
    item = player.play("accepted.walk")
    assert item is not None and item.dropped and not player.sounding()


def test_background_pad_is_the_files_quietest_part() -> None:
    x = np.concatenate((rng.normal(0, 3000, 8000), rng.normal(0, 10, 4000),
                        rng.normal(0, 3000, 8000))).astype(np.int16)
    pad = background_pad(x, 1.0)
    assert len(pad) == 16000 and np.std(pad) < 30
