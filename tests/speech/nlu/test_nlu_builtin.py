"""The built-in engine: shipped phrases, near misses, threshold, fuzzing and determinism."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from appliance.speech.nlu import INTENT_NAMES, NluResult, load_dataset, load_intent_parser
from appliance.speech.nlu.builtin import BuiltinIntentParser
from appliance.speech.nlu.dataset import intents_from_mapping

from .nlu_inputs import NEAR_MISSES, NONSENSE, VARIANTS, random_word_strings

REPO = Path(__file__).resolve().parents[3]
SHIPPED = REPO / "config" / "intents.yaml"


@pytest.fixture(scope="module")
def parser() -> BuiltinIntentParser:
    built = load_intent_parser()
    assert isinstance(built, BuiltinIntentParser)
    return built


def test_every_shipped_phrase_parses_to_its_intent(parser: BuiltinIntentParser) -> None:
    dataset = load_dataset(SHIPPED)
    wrong = [
        (phrase, intent, parser.parse(phrase).intent)
        for intent, phrases in dataset.intents.items()
        for phrase in phrases
        if parser.parse(phrase).intent != intent
    ]
    assert wrong == []


def test_phrases_with_fillers_and_case_still_parse(parser: BuiltinIntentParser) -> None:
    assert parser.parse("Please STOP now!").intent == "stop"
    assert parser.parse("  sit   down, please.").intent == "sit"
    assert parser.parse("could you speed up").intent == "speed_up"


@pytest.mark.parametrize("text", NEAR_MISSES + NONSENSE)
def test_near_misses_and_nonsense_are_no_command(parser: BuiltinIntentParser, text: str) -> None:
    result = parser.parse(text)
    assert result.intent is None, result
    assert 0.0 <= result.probability <= 1.0


def test_result_type_and_engine_name(parser: BuiltinIntentParser) -> None:
    result = parser.parse("walk")
    assert result == NluResult(intent="walk", probability=1.0, engine="builtin")
    with pytest.raises(AttributeError):
        result.intent = "stop"  # type: ignore[misc]


def test_threshold_turns_weak_commands_into_none() -> None:
    text = "walk a bit faster"  # not in the file: decided by the classifier, not the lookup
    lenient = load_intent_parser(threshold=0.0)
    strict = load_intent_parser(threshold=0.99)
    raw_intent, raw_probability = lenient.decide(text)  # type: ignore[attr-defined]
    assert raw_intent == "speed_up" and raw_probability < 0.99
    assert lenient.parse(text).intent == "speed_up"
    refused = strict.parse(text)
    assert refused.intent is None
    assert refused.probability == pytest.approx(1.0 - raw_probability)
    # Exact phrases come from the lookup with probability 1.0 and pass any threshold.
    assert strict.parse("slow down").intent == "slow_down"


def test_without_threshold_snips_procedure_turns_near_misses_into_commands() -> None:
    # Why the acceptance rule exists: the bare Snips decision calls these commands.
    parser = load_intent_parser(threshold=0.0)
    assert parser.decide("stand by me")[0] == "stand"  # type: ignore[attr-defined]
    assert parser.decide("slow and steady")[0] == "slow_down"  # type: ignore[attr-defined]


def test_threshold_out_of_range_and_unknown_engine_are_refused() -> None:
    with pytest.raises(ValueError, match="threshold"):
        load_intent_parser(threshold=1.5)
    with pytest.raises(ValueError, match="unknown NLU engine"):
        load_intent_parser(engine="rasa")


def test_training_is_deterministic() -> None:
    inputs = list(VARIANTS) + random_word_strings(100)
    dataset = load_dataset(SHIPPED)
    first, second = (BuiltinIntentParser(dataset, threshold=0.5, fitted_path=None)
                     for _ in range(2))
    assert [first.parse(t) for t in inputs] == [second.parse(t) for t in inputs]


def test_different_seed_still_gives_the_shipped_intents() -> None:
    dataset = load_dataset(SHIPPED)
    parser = BuiltinIntentParser(dataset, threshold=0.5, seed=7)
    assert all(parser.parse(p).intent == i for i, ps in dataset.intents.items() for p in ps)


def test_custom_dataset_with_a_subset_of_intents() -> None:
    dataset = intents_from_mapping({"stop": ["stop", "halt"], "walk": ["walk", "go ahead"]})
    parser = BuiltinIntentParser(dataset, threshold=0.5)
    assert parser.parse("halt").intent == "stop"
    assert parser.parse("go ahead").intent == "walk"
    assert parser.parse("sit down").intent is None


def test_variants_mostly_parse_to_a_command(parser: BuiltinIntentParser) -> None:
    # Natural variants not in the file: the engine generalises (full numbers: the benchmark).
    decided = [parser.parse(t).intent for t in VARIANTS]
    assert sum(d is not None for d in decided) >= 0.8 * len(VARIANTS)
    assert all(d in (*INTENT_NAMES, None) for d in decided)


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=200))
def test_any_unicode_text_parses_without_crashing(text: str) -> None:
    result = _FUZZ_PARSER.parse(text)
    assert result.intent in (*INTENT_NAMES, None)
    assert 0.0 <= result.probability <= 1.0


_FUZZ_PARSER = load_intent_parser()


def test_snips_engine_reports_clearly_when_unavailable(monkeypatch: pytest.MonkeyPatch) -> None:
    from appliance.speech.nlu.snips_engine import PYTHON_ENV_VAR, SnipsUnavailable

    monkeypatch.setenv(PYTHON_ENV_VAR, "/nonexistent/python3.8")
    with pytest.raises(SnipsUnavailable, match=r"CPython 3\.7/3\.8 x86_64.*make nlu-snips-venv"):
        load_intent_parser(engine="snips")
