"""The phrases scored against the audio: after a said wake word and words no rule read as a
command, every intent's phrase nearest by sound is forced through Whisper's decoder without
the prompt, and the clearly likeliest is taken. Scripted scores where the reading of them is
tested; the real model on a real recording for the scores themselves."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from appliance.speech.capture import read_wav
from appliance.speech.edit_distance import edit_distance
from appliance.speech.engine_whisper import (
    PHRASE_SCORE_MIN_LOGPROB,
    PHRASE_SCORE_MIN_MARGIN,
    WhisperRecognizer,
)
from appliance.speech.grammar import CommandVocabulary
from appliance.speech.phonetic_match import (
    PhraseMatcher,
    Pronunciations,
    _distances_with_tails,
    default_dictionary,
)
from appliance.speech.whisper_model import WhisperResult
from tests.speech.speech_helpers import DEMO_DIR
from tests.speech.test_whisper_engine import ScriptedModel, _speak

INTENTS = {"maintain": ["maintain speed", "keep moving"], "sit": ["sit down", "sit"],
           "stop": ["stop", "stop moving"], "stand": ["stand up"], "speed_up": ["speed up"]}
WINDOW = np.zeros((1, 300, 384), np.float32)  # stands in for the encoder's output


class ScoringModel(ScriptedModel):
    """Whisper's text from the script, and each phrase's mean log p from ``scores``; one
    token for "Robot," (``token_count``), so every other score is the phrase's."""

    def __init__(self, result: WhisperResult, scores: dict[str, float]) -> None:
        super().__init__(result)
        self.scores = scores
        self.scored: list[list[str]] = []

    def phrase_logprobs(self, result, texts):
        self.scored.append(list(texts))
        phrase = [t.removeprefix("Robot, ").removesuffix(".") for t in texts]
        return [np.array([-9.0, self.scores.get(p, -6.0)]) for p in phrase]


def _hear(text: str, scores: dict[str, float], *, window: np.ndarray | None = WINDOW,
          frames: tuple[int, ...] = (), unprompted: tuple[tuple[str, float], ...] = (),
          enabled: bool = True) -> tuple[list[str], ScoringModel]:
    model = ScoringModel(WhisperResult(text, "", -0.95, 0.01, unprompted, None, frames,
                                       None, window, 16000), scores)
    rec = WhisperRecognizer(CommandVocabulary.from_intents(INTENTS, "robot"),
                            model=model, phrase_scores=enabled)  # type: ignore[arg-type]
    _speak(rec, 50, 20)
    return [w.text for w in rec.finish().words], model


def test_a_text_whisper_was_sure_of_is_not_scored():
    # "Robot, slow and steady." (-0.10) scored "slow down a bit" -1.31 with the decoder
    # fitted on the training voices: a sure text is mostly what was said.
    model = ScoringModel(WhisperResult("Robot, man and speed.", "", -0.1, 0.01, (), None, (),
                                       None, WINDOW, 16000), {"maintain speed": -0.2})
    rec = WhisperRecognizer(CommandVocabulary.from_intents(INTENTS, "robot"),
                            model=model)  # type: ignore[arg-type]
    _speak(rec, 50, 20)
    words = [w.text for w in rec.finish().words]
    assert words[0] == "robot" and "maintain" not in words
    assert model.scored == []  # not even scored


def test_the_clearly_likeliest_phrase_is_taken_and_logged(caplog):
    with caplog.at_level(logging.INFO, logger="appliance.speech.engine_whisper"):
        words, model = _hear("Robot, man and speed.", {"maintain speed": -0.7, "stand up": -3.5})
    assert words == ["robot", "maintain", "speed"]
    # One candidate per intent, each intent's phrase nearest by sound to the words.
    (texts,) = model.scored
    assert len(texts) == len(INTENTS) and "Robot, maintain speed." in texts
    assert "Robot, stop." in texts or "Robot, stop moving." in texts
    assert "scored against the audio, 'maintain speed' is likeliest" in caplog.text
    assert "taken as maintain" in caplog.text


@pytest.mark.parametrize(("scores", "why"), [
    ({"maintain speed": PHRASE_SCORE_MIN_LOGPROB - 0.1}, "unlikely"),
    ({"maintain speed": -0.5, "stand up": -0.5 - PHRASE_SCORE_MIN_MARGIN + 0.1}, "no margin"),
])
def test_an_unlikely_or_unclear_phrase_gives_nothing(scores, why, caplog):
    with caplog.at_level(logging.INFO, logger="appliance.speech.engine_whisper"):
        words, _ = _hear("Robot, man and speed.", scores)
    # Whisper's mean log p (-0.95) is under its floor: the text alone gave nothing.
    assert words == [], why
    assert "not clear enough, nothing" in caplog.text


def test_a_heard_word_that_names_another_command_outweighs_the_scores_but_not_a_stop(caplog):
    # "sit" names the sit intent alone: the audio's maintain may not overrule it...
    with caplog.at_level(logging.INFO, logger="appliance.speech.engine_whisper"):
        words, _ = _hear("Robot, sit and speed.", {"maintain speed": -0.5})
    assert words == [] and "name another command" in caplog.text
    # ...but a stop is not doubted: it ends in a hold.
    words, _ = _hear("Robot, sit and stop it.", {"stop": -0.5})
    assert words == ["robot", "stop"]


@pytest.mark.parametrize(("text", "kw"), [
    ("Robot, speed.", {}),                                    # the first words: the join's
    ("Robot.", {}),                                           # the wake word alone arms
    ("What a man and speed.", {}),                            # no wake word: nothing may fire
    ("Robot, man and speed.", {"frames": (1, 3, 5, 5, 1)}),   # the wake word copied
    ("Robot, man and speed.", {"window": None}),              # no encoder output kept
    ("Robot, man and speed.", {"enabled": False}),            # [speech] off
])
def test_not_scored_without_a_said_wake_word_and_words_after_it(text, kw):
    unprompted = ((" Robot", 0.4), (",", 0.1), (" man", 0.5), (" and", 0.5), (" speed", 0.5))
    words, model = _hear(text, {"maintain speed": -0.5, "speed up": -0.5 - 2.0},
                         unprompted=unprompted if "frames" in kw else (), **kw)
    assert model.scored == []
    assert words != ["robot", "maintain", "speed"]


@pytest.mark.parametrize(("word_p", "scored"), [(0.5, True), (0.001, False)])
def test_a_text_copied_from_the_prompt_is_not_scored(word_p, scored):
    """The motors' whine written as the prompt's "Robot, stop moving.": its command words
    have no support without the prompt, so its "Robot" is no evidence of a said wake word
    either, and nothing is scored (the same text with said words is)."""
    unprompted = ((" Robot", 0.4), (",", 0.1), (" man", word_p), (" and", word_p),
                  (" speed", word_p))
    words, model = _hear("Robot, man and speed.", {"maintain speed": -0.5},
                         unprompted=unprompted, frames=(30, 3, 10, 10, 10))
    assert bool(model.scored) == scored
    assert (words == ["robot", "maintain", "speed"]) == scored


def test_each_intents_nearest_phrase_by_sound():
    vocab = CommandVocabulary.from_intents(INTENTS, "robot")
    matcher = PhraseMatcher(dict(vocab.intent_of), Pronunciations(default_dictionary()))
    nearest = matcher.nearest_of_each_intent(["man", "and", "speed"])
    assert set(nearest) == set(INTENTS)
    assert nearest["maintain"] == "maintain speed" and nearest["stop"] in INTENTS["stop"]
    # A word the dictionary lacks only leaves the choice to the others...
    assert matcher.nearest_of_each_intent(["qzxv", "keep", "moving"])["maintain"] == \
        "keep moving"
    # ...and with none known, each intent's first phrase.
    first: dict[str, str] = {}
    for phrase, intent in vocab.intent_of:
        first.setdefault(intent, phrase)
    assert matcher.nearest_of_each_intent(["qzxv"]) == first


def test_a_candidate_keeps_a_filler_said_after_it_when_its_sounds_are_heard():
    """ "robot, speed up now" written "Robot, speed up down.": the filler is in the words,
    misheard, so the candidate is the phrase with it; a filler is not taken for the length it
    adds, only where heard phones match it."""
    vocab = CommandVocabulary.from_intents(
        {**INTENTS, "speed_up": ["speed up", "speed up a bit"]}, "robot")
    pron = Pronunciations(default_dictionary())
    plain = PhraseMatcher(dict(vocab.intent_of), pron)
    with_fillers = PhraseMatcher(dict(vocab.intent_of), pron, trailing_fillers=vocab.fillers)
    assert plain.nearest_of_each_intent(["speed", "up", "down"])["speed_up"] == \
        "speed up a bit"
    assert with_fillers.nearest_of_each_intent(["speed", "up", "down"])["speed_up"] == \
        "speed up now"
    # Words with nothing after the phrase keep the plain candidates.
    for heard in (["man", "and", "speed"], ["sit", "out"], ["stand", "by", "me"]):
        assert with_fillers.nearest_of_each_intent(heard) == \
            plain.nearest_of_each_intent(heard)


def test_the_distances_with_tails_are_those_of_each_whole_sequence():
    rng = np.random.default_rng(5)
    for _ in range(200):
        ref, hyp = (list(rng.choice(list("abcd"), rng.integers(0, 7))) for _ in range(2))
        tails = [list(rng.choice(list("abcd"), rng.integers(1, 4))) for _ in range(3)]
        plain, with_tails = _distances_with_tails(ref, hyp, tails)
        assert plain == edit_distance(ref, hyp)
        assert with_tails == [edit_distance(ref + t, hyp) for t in tails]


def test_the_real_model_scores_the_said_phrase_above_the_others():
    """A shipped recording of "robot, stand up" against every phrase of this vocabulary,
    without the prompt: the said one is likeliest, by more than the margin."""
    from appliance.speech.whisper_model import WhisperModel

    model = WhisperModel()
    audio = read_wav(DEMO_DIR / "02_stand.wav").astype(np.float32) / 32768.0
    prefix = model.prompt_tokens(["Robot, stand up.", "Robot, sit down."])
    result = model.transcribe(audio, prefix, 16)
    assert result.window is not None and result.n_samples == len(audio)
    phrases = [p for ps in INTENTS.values() for p in ps]
    lead = model.token_count(" Robot,")
    scores = {p: float(np.mean(lp[lead:])) for p, lp in zip(
        phrases, model.phrase_logprobs(result, [f"Robot, {p}." for p in phrases]), strict=True)}
    best = max(scores, key=scores.__getitem__)
    others = max(v for p, v in scores.items() if p != "stand up")
    assert best == "stand up" and scores[best] >= PHRASE_SCORE_MIN_LOGPROB
    assert scores[best] - others >= PHRASE_SCORE_MIN_MARGIN
