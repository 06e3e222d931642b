"""Parity: the built-in engine against the real snips-nlu 0.20.2 on the same dataset.

Runs where the snips venv exists (``make nlu-snips-venv``; ``make test`` builds it when a
CPython 3.7/3.8 is found). Under CI=true with pyenv's Python 3.8 present, a missing venv is a
failure, not a skip. The measured agreement is printed (``pytest -s``) and written to
``out/nlu_parity.json``.
"""

from __future__ import annotations

import glob
import json
import os
from pathlib import Path

import pytest

from appliance.speech.nlu import load_dataset
from appliance.speech.nlu.builtin import BuiltinIntentParser
from appliance.speech.nlu.snips_engine import SnipsIntentParser, SnipsUnavailable, find_snips_python

from .nlu_inputs import HARD_NEAR_MISSES, NEAR_MISSES, NONSENSE, VARIANTS, random_word_strings

REPO = Path(__file__).resolve().parents[3]
SHIPPED = REPO / "config" / "intents.yaml"


def _snips_python() -> Path:
    try:
        return find_snips_python()
    except SnipsUnavailable as exc:
        pyenv_38 = glob.glob(os.path.expanduser("~/.pyenv/versions/3.8*/bin/python"))
        if os.environ.get("CI") == "true" and pyenv_38:
            pytest.fail(f"CI has {pyenv_38[0]} but no snips venv: {exc}")
        pytest.skip(f"snips parity test skipped: {exc}")


def _parity_inputs() -> list[str]:
    dataset = load_dataset(SHIPPED)
    phrases = [p for ps in dataset.intents.values() for p in ps]
    shouted = [p.upper() + "!" for p in phrases[::3]]
    inputs = [*phrases, *shouted, *VARIANTS, *NEAR_MISSES, *HARD_NEAR_MISSES, *NONSENSE]
    inputs += random_word_strings(250 - len(inputs) if len(inputs) < 250 else 60)
    return inputs


@pytest.fixture(scope="module")
def engines() -> tuple[BuiltinIntentParser, SnipsIntentParser]:
    python = _snips_python()
    dataset = load_dataset(SHIPPED)
    snips = SnipsIntentParser(dataset, threshold=0.5, python=python)
    yield BuiltinIntentParser(dataset, threshold=0.5, fitted_path=None), snips
    snips.close()


def test_snips_engine_is_the_real_package(
    engines: tuple[BuiltinIntentParser, SnipsIntentParser],
) -> None:
    _, snips = engines
    assert snips.versions["snips_nlu"] == "0.20.2"
    assert snips.versions["python"].startswith(("3.7.", "3.8."))


def test_decisions_agree_with_real_snips(
    engines: tuple[BuiltinIntentParser, SnipsIntentParser],
) -> None:
    builtin, snips = engines
    inputs = _parity_inputs()
    assert len(inputs) >= 200
    raw_snips = snips.decide_many(inputs)
    raw_builtin = [builtin.decide(t) for t in inputs]
    raw_agree = [a[0] == b[0] for a, b in zip(raw_builtin, raw_snips, strict=True)]
    final_builtin = [builtin.parse(t).intent for t in inputs]
    final_snips = [snips.acceptance.apply(t, *r)[0] for t, r in zip(inputs, raw_snips, strict=True)]
    final_agree = [a == b for a, b in zip(final_builtin, final_snips, strict=True)]
    max_probability_gap = max(abs(a[1] - b[1]) for a, b in zip(raw_builtin, raw_snips, strict=True))
    disagreements = [
        {"text": t, "builtin": a, "snips": b}
        for t, a, b, ok in zip(inputs, raw_builtin, raw_snips, raw_agree, strict=True)
        if not ok
    ]
    report = {
        "inputs": len(inputs),
        "raw_decision_agreement": sum(raw_agree) / len(inputs),
        "final_decision_agreement": sum(final_agree) / len(inputs),
        "max_probability_gap": max_probability_gap,
        "disagreements": disagreements,
        "snips_versions": snips.versions,
    }
    out = REPO / "out"
    out.mkdir(exist_ok=True)
    (out / "nlu_parity.json").write_text(json.dumps(report, indent=2))
    print(
        f"\nNLU parity over {len(inputs)} inputs: raw {report['raw_decision_agreement']:.1%}, "
        f"final {report['final_decision_agreement']:.1%}, max |dp| {max_probability_gap:.2e}"
    )
    assert disagreements == []
    # A final decision may differ only where the threshold lies between the two engines'
    # probabilities of the same class (the "sit" gap below): "BE SEATED!" at 0.5009 / 0.4996.
    straddling = [t for t, a, b, ok in zip(inputs, raw_builtin, raw_snips, final_agree,
                                           strict=True)
                  if not ok and min(a[1], b[1]) <= 0.5 <= max(a[1], b[1])]
    assert sum(final_agree) + len(straddling) == len(inputs)
    assert len(straddling) <= 1, straddling
    # Measured: identical to ~1e-15 for every class but one ("sit", up to 2.2e-3), where the
    # SGD of scikit-learn 1.x and 0.22 end one binary fit differently; see docs/nlu.md.
    assert max_probability_gap < 1e-2
