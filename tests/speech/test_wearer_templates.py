"""A wearer's templates: the DTW they are matched with, the file they live in, and how the
whisper engine uses them (only to rescue an utterance Whisper left unsure, never to override
what it heard)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from appliance.speech.engine_whisper import WhisperRecognizer
from appliance.speech.recognizer import EngineUnavailable
from appliance.speech.wearer_templates import (
    MAX_DISTANCE,
    WEARER_RULE,
    WEARER_SURE_RULE,
    TemplatesError,
    WearerTemplates,
    dtw_costs,
)
from appliance.speech.whisper_model import WhisperResult
from tests.speech.test_whisper_engine import ScriptedModel, _speak, _vocab

DIM = 16
SHA = "0" * 64


def _seq(seed: int, n: int = 40) -> np.ndarray:
    """A smooth random trajectory: neighbouring frames alike, as encoder states are."""
    rng = np.random.default_rng(seed)
    steps = rng.standard_normal((n, DIM)).astype(np.float32)
    return np.cumsum(steps, axis=0) + 3.0 * rng.standard_normal(DIM).astype(np.float32)


def _bank(*seqs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = WearerTemplates(list(seqs), ["stand"] * len(seqs), [""] * len(seqs), SHA)
    return t.bank, t.lengths


def test_dtw_is_zero_for_the_same_take_and_tolerates_another_speaking_rate():
    a = _seq(1)
    bank, lengths = _bank(a, _seq(2))
    same, other = dtw_costs(a, bank, lengths)
    assert same == pytest.approx(0.0, abs=1e-3) and other > 0.1
    slower = np.repeat(a, 2, axis=0)[::2][: len(a)]  # same length, sanity
    assert dtw_costs(slower, bank, lengths)[0] == pytest.approx(0.0, abs=1e-3)
    stretched = np.repeat(a, 3, axis=0)[::2]  # 1.5 times as long
    assert dtw_costs(stretched, bank, lengths)[0] < 0.05


def test_dtw_finds_no_path_for_a_sentence_more_than_twice_a_takes_length():
    a = _seq(1, 20)
    bank, lengths = _bank(a)
    assert np.isinf(dtw_costs(np.concatenate([a, a, a]), bank, lengths)[0])


def _templates() -> WearerTemplates:
    seqs = [_seq(10), _seq(11), _seq(20), _seq(30)]
    return WearerTemplates(seqs, ["stand", "stand", "stop", "none"],
                           ["robot, stand up", "robot, get up", "robot, stop", "robot, hello"],
                           SHA)


def test_a_noisy_copy_of_a_take_matches_its_command_with_margins():
    t = _templates()
    rng = np.random.default_rng(5)
    noisy = _seq(11) + 0.3 * rng.standard_normal((40, DIM)).astype(np.float32)
    m = t.match(noisy)
    assert m is not None and m.intent == "stand" and m.phrase == "robot, get up"
    assert m.accepted and m.distance < MAX_DISTANCE and m.margin > 0.1
    assert t.match(_seq(99)) is not None and not t.match(_seq(99)).accepted  # far from all
    assert t.match(_seq(30)).intent in ("stand", "stop")  # a negative...
    assert not t.match(_seq(30)).accepted  # ...nearest: no command
    assert t.match(_seq(11)[:3]) is None  # too short to be a word


def test_templates_round_trip_and_refuse_what_they_cannot_trust(tmp_path):
    t = _templates()
    path = tmp_path / "whisper_templates.npz"
    t.save(path)
    back = WearerTemplates.load(path, SHA, ["stand", "stop"])
    assert back.labels == t.labels and back.phrases == t.phrases
    assert np.array_equal(back.bank, t.bank)
    with pytest.raises(TemplatesError, match="other Whisper weights"):
        WearerTemplates.load(path, "1" * 64, ["stand", "stop"])
    with pytest.raises(TemplatesError, match="no intent"):
        WearerTemplates.load(path, SHA, ["stand"])  # the intents file lost "stop"
    path.write_bytes(b"not a numpy file")
    with pytest.raises(TemplatesError, match="unreadable"):
        WearerTemplates.load(path, SHA, ["stand", "stop"])
    with pytest.raises(TemplatesError, match="missing"):
        WearerTemplates.load(tmp_path / "absent.npz", SHA, ["stand", "stop"])
    bad = [_seq(1)]
    bad[0][3, 2] = np.nan
    with pytest.raises(TemplatesError, match="not finite"):
        WearerTemplates(bad, ["stand"], [""], SHA)


class TemplatedModel(ScriptedModel):
    weights_sha256 = SHA


def _engine(text: str, logprob: float, encoded: np.ndarray | None) -> WhisperRecognizer:
    vocab = _vocab()
    model = TemplatedModel(WhisperResult(text, "", logprob, 0.01, (), encoded))
    return WhisperRecognizer(vocab, model=model, templates=_templates())  # type: ignore[arg-type]


def _heard(rec: WhisperRecognizer) -> list[str]:
    _speak(rec, 50, 20)
    return [w.text for w in rec.finish().words]


def test_an_unsure_text_near_a_take_is_read_as_the_takes_command(caplog):
    near_stand = _seq(10) + 0.01
    with caplog.at_level(logging.INFO, logger="appliance.speech.engine_whisper"):
        assert _heard(_engine("Robot, sand op.", -1.4, near_stand)) == ["robot", "stand", "up"]
    assert any("taken as stand" in r.getMessage() for r in caplog.records)
    # Whisper heard nothing at all: the take still speaks for the wearer.
    assert _heard(_engine("", 0.0, near_stand)) == ["robot", "stand", "up"]


@pytest.mark.parametrize(("text", "logprob", "encoded_seed", "words"), [
    # Sure of a text that is no command, and as near a negative take as a command: what was
    # said.
    ("Robot, what time is it?", -0.2, 30, ["robot", "<other>"]),
    # Whisper's own command is never overridden by a take of another one.
    ("Robot, stop.", -0.2, 10, ["robot", "stop"]),
    # Unsure, but far from every take: nothing.
    ("Robot, sand op.", -1.4, 99, []),
    # Unsure, and a negative take is as near as a command: nothing.
    ("Robot, hello.", -1.4, 30, []),
])
def test_templates_never_override_what_whisper_heard_or_guess(text, logprob, encoded_seed,
                                                              words):
    heard = _heard(_engine(text, logprob, _seq(encoded_seed)))
    assert heard[: len(words)] == words
    if words and words[-1] == "<other>":
        assert set(heard[1:]) == {"<other>"}


def _between_the_rules() -> np.ndarray:
    """An utterance between a "stand" take and a negative: near enough the take for the rule
    over unsure texts, not for the stricter one."""
    t = _templates()
    for a in np.linspace(0.0, 1.0, 201):
        q = ((1 - a) * _seq(10) + a * _seq(30)).astype(np.float32)
        m = t.match(q)
        if (m is not None and m.intent == "stand" and m.accepted_by(WEARER_RULE)
                and not m.accepted_by(WEARER_SURE_RULE)):
            return q
    raise AssertionError("no utterance between the two rules")


def test_over_a_sure_text_only_a_take_far_clearer_than_every_negative_speaks():
    """The real near misses are texts Whisper was sure of ("robot, keep quiet"): over them a
    take speaks only under the stricter rule, and never without the wake word."""
    between = _between_the_rules()
    assert _heard(_engine("Robot, sand op.", -1.4, between)) == ["robot", "stand", "up"]
    assert "stand" not in _heard(_engine("Robot, what time is it?", -0.2, between))
    # The wearer's own take, far from every negative: taken even over a sure text...
    assert _heard(_engine("Robot, go to change.", -0.2, _seq(10))) == ["robot", "stand", "up"]
    # ...but never without the wake word in what Whisper wrote.
    assert "stand" not in _heard(_engine("Go to change.", -0.2, _seq(10)))


def test_over_a_text_copied_from_the_prompt_a_take_needs_the_stricter_rule():
    """Command words with no support without the prompt (a copy of it, ``_words``) are no
    evidence for that command: the wearer's takes then speak only under the sure rule, even
    where Whisper was unsure (a tune voice's "robot, hello there" became slow_down so)."""
    between = _between_the_rules()
    copied = ((" Robot", 0.2), (",", 0.5), (" stand", 0.001), (" up", 0.002), (".", 0.5))
    said = ((" Robot", 0.2), (",", 0.5), (" stand", 0.4), (" up", 0.5), (".", 0.5))

    def engine(unprompted, encoded):
        model = TemplatedModel(WhisperResult("Robot, stand up.", "", -0.8, 0.01, unprompted,
                                             encoded))
        return WhisperRecognizer(_vocab(), model=model,  # type: ignore[arg-type]
                                 templates=_templates())

    assert _heard(engine(said, between)) == ["robot", "stand", "up"]  # heard by Whisper
    assert _heard(engine(copied, between)) == []  # a copy, and the take not clear enough
    # The take itself, far from every negative: clear enough under the stricter rule too.
    assert _heard(engine(copied, _seq(10))) == ["robot", "stand", "up"]


def test_templates_of_other_whisper_weights_are_refused_by_the_engine():
    class OtherWeights(ScriptedModel):
        weights_sha256 = "f" * 64

    with pytest.raises(EngineUnavailable, match="other Whisper weights"):
        WhisperRecognizer(_vocab(), model=OtherWeights(  # type: ignore[arg-type]
            WhisperResult("", "", 0.0, 1.0)), templates=_templates())


@pytest.fixture(scope="module")
def whisper_pipeline():
    from appliance.speech.pipeline import SpeechPipeline

    return SpeechPipeline.from_config(engine="whisper", wearer="")


def test_with_whisper_the_default_engine_judges_whether_a_take_is_another_command(
        whisper_pipeline):
    """Enrollment's "sounded like another command": the engine that will hear the wearer."""
    from appliance.speech.capture import read_wav
    from appliance.speech.enrollment import OTHER_COMMAND_P, Step, check_take
    from appliance.speech.wearer_cli import pipeline_judge
    from appliance.speech.wearer_enroll import TakeRuns
    from tests.speech.speech_helpers import DEMO_DIR

    runs = TakeRuns(whisper_pipeline)
    judge = pipeline_judge(runs)
    stop = read_wav(DEMO_DIR / "06_stop.wav")
    label, p = judge(stop)
    assert label == "wake:stop" and 0.0 < p <= 1.0
    assert judge(np.zeros(16000, np.int16)) == ("none", 0.0)
    # The run is kept for the report and the templates: the same audio is not run again.
    assert runs.computed == 2
    assert judge(stop.copy()) == (label, p) and runs.computed == 2
    assert runs.run(stop).states is not None and runs.run(stop).states.shape[1] == 384
    prompted_stand = Step("cmd01-stand", "command", "robot, stand up", "wake:stand")
    verdict = check_take(stop, prompted_stand, noise_floor_db=None, heard=judge)
    assert verdict.ok is (p < OTHER_COMMAND_P)
    if not verdict.ok:
        assert verdict.reason == "sounded like stop"
    prompted_stop = Step("cmd03-stop", "command", "robot, stop", "wake:stop")
    assert check_take(stop, prompted_stop, noise_floor_db=None, heard=judge).ok


def test_take_runs_refuse_a_pipeline_with_templates(whisper_pipeline):
    """The kept runs are the generic engine's: with templates set they would be another
    engine's answers, so a run then is an error, not a silent mix."""
    from appliance.speech.wearer_enroll import TakeRuns

    runs = TakeRuns(whisper_pipeline)
    whisper_pipeline.recognizer.templates = object()
    try:
        with pytest.raises(RuntimeError, match="templates set"):
            runs.run(np.zeros(16000, np.int16))
    finally:
        whisper_pipeline.recognizer.templates = None
