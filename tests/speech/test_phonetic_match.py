"""The command phrase nearest by sound: the dictionary lookup, the distance, the rule, and
the whisper engine reading Whisper's misheard words through it."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from appliance.speech.edit_distance import edit_distance
from appliance.speech.engine_whisper import OTHER_TOKEN, WhisperRecognizer
from appliance.speech.grammar import CommandVocabulary
from appliance.speech.nlu import default_dataset_path, load_dataset
from appliance.speech.phonetic_match import (
    MAX_DISTANCE,
    PhraseMatcher,
    Pronunciations,
    default_dictionary,
)
from appliance.speech.whisper_model import WhisperResult
from tests.speech.test_whisper_engine import ScriptedModel

TINY_DICT = """'bout B AW T
a AH
a(2) EY
a's EY Z
halt HH AO L T
haul HH AO L
hold HH OW L D
zebra Z IY B R AH
"""


def test_the_lookup_finds_every_word_of_a_sorted_dictionary_and_the_first_pronunciation(
        tmp_path: Path):
    path = tmp_path / "tiny.dict"
    path.write_text(TINY_DICT)
    pron = Pronunciations(path)
    assert pron.phones("'bout") == ("B", "AW", "T")  # the first line
    assert pron.phones("a") == ("AH",)               # not its alternate "(2)"
    assert pron.phones("a's") == ("EY", "Z")
    assert pron.phones("zebra") == ("Z", "IY", "B", "R", "AH")  # the last line
    for missing in ("aa", "halts", "zzz", "", "two words"):
        assert pron.phones(missing) is None
    assert pron.spell(["haul", "a"]) == ("HH", "AO", "L", "AH")
    assert pron.spell(["haul", "nope"]) is None
    empty = tmp_path / "empty.dict"
    empty.write_text("")
    assert Pronunciations(empty).phones("a") is None


def test_the_shipped_dictionary_agrees_with_a_full_read_of_it():
    path = default_dictionary()
    first: dict[str, tuple[str, ...]] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        word, _, phones = line.partition(" ")
        if "(" not in word:
            first.setdefault(word, tuple(phones.split()))
    words = sorted(first)
    pick = [words[i] for i in np.random.default_rng(5).choice(len(words), 500, replace=False)]
    pron = Pronunciations(path)
    assert all(pron.phones(w) == first[w] for w in [*pick, words[0], words[-1]])


def test_the_phone_distance_is_levenshtein():
    assert edit_distance("abc", "abc") == 0
    assert edit_distance("abc", "abd") == 1
    assert edit_distance("abc", "ab") == 1
    assert edit_distance("", "abc") == 3
    assert edit_distance("kitten", "sitting") == 3


@pytest.fixture(scope="module")
def matcher() -> PhraseMatcher:
    vocab = CommandVocabulary.from_intents(load_dataset(default_dataset_path()).intents,
                                           "robot")
    return PhraseMatcher(dict(vocab.intent_of), Pronunciations(default_dictionary()))


@pytest.mark.parametrize(("heard", "intent"), [
    ("work forward", "walk"),          # W ER K for W AO K
    ("pick up the face", "speed_up"),  # F for P
    ("hot so fast", "slow_down"),      # "not so fast"
    ("haul", "stop"),                  # "halt": 1 of its 4 phones
    ("start moving", "stop"),          # 2 of 9 from "stop moving": never a walk
])
def test_a_word_misheard_by_one_sound_is_taken_as_its_phrase(matcher, heard, intent):
    match = matcher.nearest(heard.split())
    assert match is not None and match.accepted and match.intent == intent


@pytest.mark.parametrize("heard", [
    "stay here",          # 0.29 from "stop here": a near miss, not a stop
    "go down",            # 0.33 from "slow down" ("robot, good night")
    "help me up",         # "robot, hurry up" in a fan: near "help me get up", no stand
    "what time is it", "stand by me", "keep quiet", "hold on",
    "slow forward",       # "robot, slower": 0.25 from "go forward", but "slow" is said
])
def test_what_is_farther_than_a_quarter_of_the_phones_is_no_command(matcher, heard):
    match = matcher.nearest(heard.split())
    assert match is None or not match.accepted
    if match is not None:
        assert match.distance > MAX_DISTANCE or match.margin < 0.1 or match.conflict


def test_a_phrase_of_another_intent_among_the_words_is_not_settled_by_sound(matcher):
    match = matcher.nearest(["slow", "forward"])
    assert match is not None and match.distance <= MAX_DISTANCE and match.margin >= 0.1
    assert match.conflict == "slow" and not match.accepted
    same = matcher.nearest(["work", "faster"])  # "faster" is the match's own intent's
    assert same is not None and same.intent == "speed_up" and same.accepted


def test_a_word_the_dictionary_lacks_gives_no_match(matcher):
    assert matcher.nearest(["work", "forwardzz"]) is None
    assert matcher.nearest([]) is None


def _finish(text: str, logprob: float = -0.2, support: float = 0.5,
            unprompted: tuple[tuple[str, float], ...] | None = None) -> list[str]:
    """What the engine reads from ``text``; every word has probability ``support`` without
    the prompt unless ``unprompted`` gives each token's."""
    vocab = CommandVocabulary.from_intents(load_dataset(default_dataset_path()).intents,
                                           "robot")
    if unprompted is None:
        unprompted = tuple((f" {w}", support) for w in text.split())
    rec = WhisperRecognizer(vocab, model=ScriptedModel(  # type: ignore[arg-type]
        WhisperResult(text, "", logprob, 0.0, unprompted)))
    rec.start()
    for _ in range(50):
        rec.feed(np.full(160, 8000, np.int16))
    for _ in range(20):
        rec.feed(np.full(160, 10, np.int16))
    return [w.text for w in rec.finish().words]


def test_the_engine_reads_a_misheard_command_by_its_sound_and_logs_it(caplog):
    with caplog.at_level(logging.INFO, logger="appliance.speech.engine_whisper"):
        assert _finish("Robot, work forward, please.") == ["robot", "walk", "forward"]
    assert "sounds nearest 'walk forward'" in caplog.text


@pytest.mark.parametrize(("text", "logprob", "support", "words"), [
    ("Work forward.", -0.2, 0.5, [OTHER_TOKEN, "forward"]),  # no wake word: nothing fires
    ("Robot, work forward.", -1.5, 0.5, []),       # too unsure: refused before any reading
    ("Robot, work forward.", -0.2, 0.0, []),  # copied, not said: nothing heard
    ("Robot, stay here.", -0.2, 0.5, ["robot", "stay", "here", OTHER_TOKEN]),  # a near miss
])
def test_the_reading_by_sound_adds_nothing_where_the_text_is_refused(text, logprob, support,
                                                                     words):
    assert _finish(text, logprob, support) == words


def test_a_text_with_one_copied_word_is_not_read_by_its_sound(caplog):
    """A lone "robot" of Pico en-US, written "Robot. Robot, roll forward.": "roll" has p=0.39
    without the prompt, "forward" 0.0004, the mean 0.2 passes the support check, and "roll
    forward" is 0.25 from "go forward". Read by its sound it was a walk from the wake word
    alone; each word must have been heard."""
    def finish(forward_p: float) -> list[str]:
        return _finish("Robot. Robot, roll forward.", -0.45, unprompted=(
            (" Robot", 0.07), (".", 0.22), (" Robot", 0.09), (",", 0.01), (" roll", 0.39),
            (" forward", forward_p), (".", 0.83)))

    with caplog.at_level(logging.INFO, logger="appliance.speech.engine_whisper"):
        copied = finish(0.0004)
    assert "walk" not in copied and "go" not in copied and OTHER_TOKEN in copied
    assert "copied, not read by its sound" in caplog.text
    assert finish(0.3) == ["robot", "go", "forward"]  # both words heard: read by its sound
