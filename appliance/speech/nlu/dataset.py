"""Reading and validating the intents file (``config/intents.yaml``, Snips NLU dataset YAML).

The intents file decides which words can move the exoskeleton, so it is treated as untrusted
input: every problem (YAML syntax, an unknown intent name, an empty phrase list, a phrase in
two intents, Snips slot syntax we do not support) is refused with a ``DatasetError`` that names
the file and the line. Line numbers come from PyYAML's node marks: the file is composed into
nodes first and walked by hand, because plain ``yaml.safe_load`` throws the marks away.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from appliance.settings import ConfigError
from appliance.speech.nlu.text import normalize, tokenize_light

# The intents the motion controller understands (MotionController.handle_intent).
INTENT_NAMES: tuple[str, ...] = (
    "maintain",
    "stand",
    "sit",
    "stop",
    "walk",
    "slow_down",
    "speed_up",
)

# Keys a Snips intent document may have; "slots" is valid Snips but not supported here.
_INTENT_KEYS = frozenset({"type", "name", "utterances"})
_MAX_UTTERANCE_CHARS = 200
# Snips' chunk syntax "[slot_name:entity](value)" marks slots; a plain command has none.
_SLOT_SYNTAX = re.compile(r"[\[\]()]")


class DatasetError(ConfigError):
    """The intents file is unreadable or invalid; the message names the file and line."""

    def __init__(self, path: Path | str, line: int | None, message: str) -> None:
        self.path = str(path)
        self.line = line
        key = f"line {line}" if line is not None else "file"
        super().__init__(key, message, source=self.path)


@dataclass(frozen=True)
class Dataset:
    """Validated intents: intent name -> example phrases, in file order.

    ``language`` is always "en" (the shipped language resources are English).
    """

    intents: dict[str, list[str]]
    path: Path | None = None
    language: str = "en"
    # (intent, phrase) -> 1-based line of the phrase, for error messages further down.
    lines: dict[tuple[str, str], int] = field(default_factory=dict, compare=False, repr=False)

    def to_snips_json(self) -> dict[str, object]:
        """The same data as a Snips JSON dataset (what ``snips-nlu generate-dataset`` makes)."""
        return {
            "language": self.language,
            "entities": {},
            "intents": {
                name: {"utterances": [{"data": [{"text": text}]} for text in phrases]}
                for name, phrases in self.intents.items()
            },
        }


def _line(node: yaml.Node) -> int:
    return int(node.start_mark.line) + 1


def _scalar_text(node: yaml.Node, path: Path, what: str) -> str:
    if not isinstance(node, yaml.ScalarNode) or node.tag != "tag:yaml.org,2002:str":
        raise DatasetError(path, _line(node), f"{what} must be a text string")
    return str(node.value)


def _parse_document(
    doc: yaml.Node, path: Path, seen: dict[str, int]
) -> tuple[str, list[tuple[str, int]]]:
    if not isinstance(doc, yaml.MappingNode):
        raise DatasetError(
            path, _line(doc), "each document must be a mapping with type, name, utterances"
        )
    values: dict[str, yaml.Node] = {}
    for key_node, value_node in doc.value:
        key = _scalar_text(key_node, path, "a key")
        if key not in _INTENT_KEYS:
            hint = " (slots and entities are not supported)" if key == "slots" else ""
            raise DatasetError(
                path, _line(key_node), f"unknown key {key!r}; expected type, name, utterances{hint}"
            )
        if key in values:
            raise DatasetError(path, _line(key_node), f"duplicate key {key!r}")
        values[key] = value_node
    for required in ("type", "name", "utterances"):
        if required not in values:
            raise DatasetError(path, _line(doc), f"missing key {required!r}")
    doc_type = _scalar_text(values["type"], path, "type")
    if doc_type != "intent":
        raise DatasetError(
            path, _line(values["type"]), f"type {doc_type!r} is not supported; expected 'intent'"
        )
    name = _scalar_text(values["name"], path, "name")
    if name not in INTENT_NAMES:
        raise DatasetError(
            path,
            _line(values["name"]),
            f"unknown intent {name!r}; expected one of {', '.join(INTENT_NAMES)}",
        )
    if name in seen:
        raise DatasetError(
            path,
            _line(values["name"]),
            f"intent {name!r} is defined twice (first on line {seen[name]})",
        )
    seen[name] = _line(values["name"])
    utterances_node = values["utterances"]
    if not isinstance(utterances_node, yaml.SequenceNode):
        raise DatasetError(path, _line(utterances_node), "utterances must be a list of phrases")
    if not utterances_node.value:
        raise DatasetError(path, _line(utterances_node), f"intent {name!r} has no utterances")
    phrases: list[tuple[str, int]] = []
    for item in utterances_node.value:
        text = _scalar_text(item, path, "an utterance").strip()
        if not text:
            raise DatasetError(path, _line(item), "empty utterance")
        if len(text) > _MAX_UTTERANCE_CHARS:
            raise DatasetError(
                path, _line(item), f"utterance longer than {_MAX_UTTERANCE_CHARS} characters"
            )
        if _SLOT_SYNTAX.search(text):
            raise DatasetError(
                path, _line(item), f"utterance {text!r}: slot syntax [..](..) is not supported"
            )
        if not tokenize_light(text):
            raise DatasetError(path, _line(item), f"utterance {text!r} has no words")
        phrases.append((text, _line(item)))
    return name, phrases


def parse_dataset_text(text: str, path: Path | str = "<string>") -> Dataset:
    """Validate intents YAML given as text (``path`` is only used in messages)."""
    src = Path(path)
    try:
        documents = [
            doc for doc in yaml.compose_all(text, Loader=yaml.SafeLoader) if doc is not None
        ]
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = int(mark.line) + 1 if mark is not None else None
        raise DatasetError(src, line, f"invalid YAML: {exc.problem or exc}") from None
    except yaml.YAMLError as exc:
        raise DatasetError(src, None, f"invalid YAML: {exc}") from None
    if not documents:
        raise DatasetError(src, None, "no intents defined")
    seen: dict[str, int] = {}
    intents: dict[str, list[str]] = {}
    lines: dict[tuple[str, str], int] = {}
    owner: dict[str, tuple[str, int]] = {}  # normalised phrase -> (intent, line)
    for doc in documents:
        name, phrases = _parse_document(doc, src, seen)
        kept: list[str] = []
        for phrase, line in phrases:
            key = " ".join(normalize(t) for t in tokenize_light(phrase))
            if key in owner:
                other, other_line = owner[key]
                where = "" if other == name else f" of intent {other!r}"
                raise DatasetError(
                    src, line, f"utterance {phrase!r} repeats line {other_line}{where}"
                )
            owner[key] = (name, line)
            kept.append(phrase)
            lines[(name, phrase)] = line
        intents[name] = kept
    return Dataset(intents=intents, path=src if str(path) != "<string>" else None, lines=lines)


def load_dataset(path: str | Path) -> Dataset:
    """Read and validate an intents file; any problem is a ``DatasetError`` naming the line."""
    src = Path(path)
    try:
        raw = src.read_bytes()
    except OSError as exc:
        raise DatasetError(src, None, f"cannot read intents file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise DatasetError(src, line, "intents file is not valid UTF-8") from None
    return parse_dataset_text(text, src)


def intents_from_mapping(intents: Mapping[str, list[str]]) -> Dataset:
    """Build a ``Dataset`` from a Python mapping (tests, benchmarks), with the same checks."""
    docs = [
        yaml.safe_dump(
            {"type": "intent", "name": name, "utterances": list(phrases)}, sort_keys=False
        )
        for name, phrases in intents.items()
    ]
    return parse_dataset_text("---\n" + "---\n".join(docs))
