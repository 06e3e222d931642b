"""The intents file: shipped content and refusal of malformed files with the right line."""

from __future__ import annotations

from pathlib import Path

import pytest

from appliance.speech.nlu import INTENT_NAMES, DatasetError, default_dataset_path, load_dataset
from appliance.speech.nlu.dataset import parse_dataset_text

REPO = Path(__file__).resolve().parents[3]
SHIPPED = REPO / "config" / "intents.yaml"
PACKAGED = REPO / "appliance" / "speech" / "nlu" / "data" / "intents.yaml"

PAPER_PHRASES = {
    "maintain": ["keep moving", "don't change", "maintain speed"],
    "stand": ["stand up", "stand"],
    "sit": ["sit down", "sit"],
    "stop": ["stop moving", "stop"],
    "walk": ["walk forward", "walk", "move forward", "move", "forward"],
    "slow_down": ["slow down", "slow"],
    "speed_up": ["speed up", "go faster", "faster"],
}


def test_shipped_file_has_every_intent_and_the_papers_phrases() -> None:
    dataset = load_dataset(SHIPPED)
    assert sorted(dataset.intents) == sorted(INTENT_NAMES)
    for intent, phrases in PAPER_PHRASES.items():
        assert set(phrases) <= set(dataset.intents[intent]), intent


def test_wake_word_is_not_part_of_any_phrase() -> None:
    dataset = load_dataset(SHIPPED)
    assert not [p for ps in dataset.intents.values() for p in ps if "robot" in p.lower()]


def test_packaged_copy_is_identical_to_config() -> None:
    # The wheel carries data/intents.yaml; it must never drift from config/intents.yaml.
    assert PACKAGED.read_bytes() == SHIPPED.read_bytes()
    assert default_dataset_path() == SHIPPED


def _error(text: str) -> DatasetError:
    with pytest.raises(DatasetError) as info:
        parse_dataset_text(text, "intents.yaml")
    return info.value


def test_yaml_syntax_error_names_the_line() -> None:
    err = _error("---\ntype: intent\nname: stop\nutterances:\n  - stop\n  - [unclosed\n")
    assert err.line == 7 or err.line == 6
    assert "intents.yaml: line" in str(err)


def test_bad_indentation_names_its_line() -> None:
    err = _error("---\ntype: intent\nname: stop\nutterances:\n  - stop\n - halt\n")
    assert err.line == 6


@pytest.mark.parametrize(
    ("text", "line", "fragment"),
    [
        ("---\ntype: intent\nname: jump\nutterances: [jump]\n", 3, "unknown intent 'jump'"),
        ("---\ntype: intent\nname: stop\nutterances: []\n", 4, "no utterances"),
        ("---\ntype: intent\nname: stop\nutterances:\n  - stop\n  - ''\n", 6, "empty utterance"),
        ("---\ntype: entity\nname: stop\nutterances: [x]\n", 2, "not supported"),
        ("---\ntype: intent\nname: stop\n", 2, "missing key 'utterances'"),
        ("---\ntype: intent\nname: stop\nutterances: [stop]\nslots: []\n", 5, "slots"),
        ("---\ntype: intent\nname: stop\nutterances:\n  - 3\n", 5, "text string"),
        ("---\ntype: intent\nname: sit\nutterances:\n  - sit [x:y](z)\n", 5, "slot syntax"),
        ("---\ntype: intent\nname: sit\nutterances:\n  - '...'\n", 5, "no words"),
        ("- just a list\n", 1, "mapping"),
        (
            "---\ntype: intent\nname: sit\nutterances: [sit]\n---\ntype: intent\nname: sit\n"
            "utterances: [seat]\n",
            7,
            "defined twice",
        ),
        (
            "---\ntype: intent\nname: sit\nutterances:\n  - sit down\n---\ntype: intent\n"
            "name: stand\nutterances:\n  - Sit  Down\n",
            10,
            "repeats line 5 of intent 'sit'",
        ),
    ],
)
def test_invalid_content_is_refused_with_its_line(text: str, line: int, fragment: str) -> None:
    err = _error(text)
    assert err.line == line, str(err)
    assert fragment in str(err)


def test_empty_file_missing_file_and_bad_encoding(tmp_path: Path) -> None:
    assert "no intents" in str(_error("# nothing\n"))
    with pytest.raises(DatasetError, match="cannot read"):
        load_dataset(tmp_path / "absent.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"---\ntype: intent\nname: stop\nutterances:\n  - st\xffop\n")
    with pytest.raises(DatasetError) as info:
        load_dataset(bad)
    assert info.value.line == 5
