import json

import pytest

from appliance.speech.grammar import CommandVocabulary, jsgf_grammar, vosk_grammar
from appliance.speech.nlu import default_dataset_path, load_dataset

INTENTS = {"stop": ["stop", "Stop moving!", "robot stop"], "sit": ["sit down", "please sit"]}


def test_phrases_are_normalized_deduplicated_and_without_wake_or_fillers():
    v = CommandVocabulary.from_intents(INTENTS, "Robot")
    assert v.wake_word == "robot"
    assert set(v.phrases) == {"stop", "stop moving", "sit down", "sit"}
    assert v.phrases[0] in ("stop moving", "sit down")  # longest first
    assert not set(v.garbage) & {"stop", "moving", "sit", "down", "robot", "please"}


def test_complete_command():
    v = CommandVocabulary.from_intents(INTENTS, "robot")
    assert v.is_complete_command(["robot", "please", "sit", "down"])
    assert v.is_complete_command(["hey", "robot", "stop"])
    assert not v.is_complete_command(["robot"])
    assert not v.is_complete_command(["robot", "sit", "stop"])
    assert not v.is_complete_command(["stop"])


def test_shipped_intents_compile_into_a_pocketsphinx_grammar():
    from appliance.speech.engine_pocketsphinx import PocketsphinxRecognizer
    from appliance.speech.recognizer import PocketsphinxSettings

    v = CommandVocabulary.from_intents(load_dataset(default_dataset_path()).intents, "robot")
    rec = PocketsphinxRecognizer(v, PocketsphinxSettings())
    assert "robot" in rec.grammar and "<garbage>" in rec.grammar
    assert {"stand up", "sit down", "stop", "slow down", "speed up"} <= set(rec.vocab.phrases)


def test_vosk_grammar_has_unk_and_is_json():
    g = vosk_grammar(CommandVocabulary.from_intents(INTENTS, "robot"))
    assert g[-1] == "[unk]" and "robot" in g and "stop moving" in g
    json.dumps(g)


def test_jsgf_without_garbage():
    g = jsgf_grammar(CommandVocabulary.from_intents(INTENTS, "robot"), 0.0)
    assert "<garbage>" not in g and "public <utterance> = [<filler>] robot" in g


def test_empty_intents_refused():
    with pytest.raises(ValueError):
        CommandVocabulary.from_intents({"stop": ["robot", "please"]}, "robot")


def test_the_words_that_name_one_command_alone():
    vocab = CommandVocabulary.from_intents(load_dataset(default_dataset_path()).intents,
                                           "robot")
    naming = vocab.naming_words()
    for word, intent in (("keep", "maintain"), ("sit", "sit"), ("slow", "slow_down"),
                         ("faster", "speed_up"), ("stand", "stand"), ("stop", "stop"),
                         ("forward", "walk"), ("don't", "maintain")):
        assert naming[word] == intent
    # Shared by two intents ("sit down", "slow down"; "speed up", "stand up"), or inside a
    # phrase only: they name nothing.
    for word in ("down", "up", "go", "walking", "speed", "this", "right", "the"):
        assert word not in naming
