"""The shipped fitted-model file: current, used only when it matches, refused when malformed."""

from __future__ import annotations

import json
import logging
import math
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from appliance.speech.nlu import load_dataset
from appliance.speech.nlu.builtin import BuiltinIntentParser
from appliance.speech.nlu.dataset import intents_from_mapping
from appliance.speech.nlu.fitted import (
    SHIPPED_PATH,
    FittedModelError,
    StaleFittedModel,
    load_fitted,
    parse_fitted,
)

from .nlu_inputs import NEAR_MISSES, NONSENSE, VARIANTS, random_word_strings

REPO = Path(__file__).resolve().parents[3]
SHIPPED = REPO / "config" / "intents.yaml"


@pytest.fixture(scope="module")
def trained() -> BuiltinIntentParser:
    return BuiltinIntentParser(load_dataset(SHIPPED), threshold=0.5, fitted_path=None)


@pytest.fixture(scope="module")
def from_file() -> BuiltinIntentParser:
    return BuiltinIntentParser(load_dataset(SHIPPED), threshold=0.5)


def test_the_shipped_file_is_what_training_gives_today(
        trained: BuiltinIntentParser, from_file: BuiltinIntentParser) -> None:
    """Fails when the intents file, resources or training changed without refreshing the file
    (`python -m appliance.speech.nlu.fitted` rewrites it)."""
    assert from_file.report.source == "fitted file"
    assert trained.report.source == "trained"
    a, b = trained.fitted(), from_file.fitted()
    assert (a.key, a.lookup, a.vocabulary, a.class_names) == (
        b.key, b.lookup, b.vocabulary, b.class_names)
    for x, y in zip(a.idf + a.intercept, b.idf + b.intercept, strict=True):
        assert math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12)
    for cx, cy in zip(a.coef_columns, b.coef_columns, strict=True):
        assert all(math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12) for x, y in zip(cx, cy,
                                                                                   strict=True))
    inputs = [*VARIANTS, *NEAR_MISSES, *NONSENSE, *random_word_strings(300)]
    assert [trained.parse(t) for t in inputs] == [from_file.parse(t) for t in inputs]


def test_starting_from_the_file_imports_neither_sklearn_nor_scipy() -> None:
    code = ("import sys; from appliance.speech.nlu import load_intent_parser;"
            "p = load_intent_parser(); assert p.parse('stand up').intent == 'stand';"
            "print(p.report.source, 'sklearn' in sys.modules, 'scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True,
                         capture_output=True, text=True)
    assert out.stdout.split() == ["fitted", "file", "False", "False"]


def test_an_edited_intents_file_trains_instead_of_using_the_stale_file(
        caplog: pytest.LogCaptureFixture) -> None:
    dataset = intents_from_mapping({"stop": ["stop", "halt"], "walk": ["walk", "go ahead"]})
    with caplog.at_level(logging.INFO, logger="appliance.speech.nlu.builtin"):
        parser = BuiltinIntentParser(dataset, threshold=0.5)
    assert parser.report.source == "trained"
    assert "not used" in caplog.text
    assert parser.parse("halt").intent == "stop"
    assert parser.parse("sit down").intent is None  # the shipped model would say "sit"
    with pytest.raises(StaleFittedModel):
        load_fitted(SHIPPED_PATH, parser.key)


def _shipped() -> dict[str, object]:
    data = json.loads(SHIPPED_PATH.read_text(encoding="utf-8"))
    assert isinstance(data, dict)
    return data


def _mutate(field: str, value: object) -> str:
    data = _shipped()
    data[field] = value
    return json.dumps(data)


@pytest.mark.parametrize(("text", "message"), [
    ("{not json", "not JSON"),
    ("[]", "not a exovoice-nlu-fitted/1 file"),
    (_mutate("format", "exovoice-nlu-fitted/0"), "not a exovoice-nlu-fitted/1 file"),
    (_mutate("idf", [float("nan")] * len(_shipped()["idf"])), "not a finite number"),
    (_mutate("idf", [1.0] * 3), "idf: expected a list of"),
    (_mutate("intercept", [True] * 8), "not a finite number"),
    (_mutate("class_names", ["stand", "fly"]), "class_names"),
    (_mutate("class_names", ["stand", "stand"]), "class_names"),
    (_mutate("lookup", {"jump": "jump"}), "lookup"),
    (_mutate("vocabulary", {"a": 0, "b": 0}), "vocabulary"),
    (_mutate("coef_columns", []), "coef_columns"),
    (_mutate("intercept", [10 ** 400] * 8), "malformed"),
    ("[" * 100_000 + "]" * 100_000, "malformed|not a"),
])
def test_malformed_files_are_refused_with_a_reason(text: str, message: str) -> None:
    key = str(_shipped()["key"])
    with pytest.raises(FittedModelError, match=message):
        parse_fitted(text, key)


def test_a_corrupt_file_is_refused_loudly_and_the_parser_trains(
        tmp_path: Path, caplog: pytest.LogCaptureFixture, trained: BuiltinIntentParser) -> None:
    bad = tmp_path / "fitted.json"
    bad.write_text(_mutate("idf", ["inf"] * 61), encoding="utf-8")
    with caplog.at_level(logging.WARNING, logger="appliance.speech.nlu.builtin"):
        parser = BuiltinIntentParser(load_dataset(SHIPPED), threshold=0.5, fitted_path=bad)
    assert parser.report.source == "trained"
    assert "refused" in caplog.text
    assert [parser.parse(t) for t in VARIANTS] == [trained.parse(t) for t in VARIANTS]
    bad.write_bytes(b"\xff\xfe garbage")
    with pytest.raises(FittedModelError, match="unreadable"):
        load_fitted(bad, parser.key)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(position=st.integers(min_value=0), replacement=st.text(max_size=4))
def test_mutated_files_never_raise_anything_but_a_refusal(position: int,
                                                          replacement: str) -> None:
    text = SHIPPED_PATH.read_text(encoding="utf-8")
    at = position % len(text)
    mutated = text[:at] + replacement + text[at + 1:]
    key = str(_shipped()["key"])
    try:
        model = parse_fitted(mutated, key)
    except FittedModelError:
        return
    # Accepted: then it is complete and consistent (a harmless edit, e.g. whitespace/digits).
    assert len(model.idf) == len(model.vocabulary) == len(model.coef_columns)
    assert all(len(c) == len(model.class_names) for c in model.coef_columns)
