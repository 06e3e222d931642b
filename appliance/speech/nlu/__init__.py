"""Natural language understanding: a recognised phrase (wake word already stripped) -> intent.

``load_intent_parser(engine="builtin")`` trains an intent parser on the intents file
(``config/intents.yaml``, Snips NLU dataset YAML) and returns an object whose
``parse(text) -> NluResult`` gives one of maintain, stand, sit, stop, walk, slow_down,
speed_up, or ``None`` for "no command". See docs/nlu.md.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

from appliance.speech.nlu.acceptance import DEFAULT_THRESHOLD
from appliance.speech.nlu.dataset import INTENT_NAMES, Dataset, DatasetError, load_dataset
from appliance.speech.nlu.result import NluResult

ENGINES: tuple[str, ...] = ("builtin", "snips")

__all__ = [
    "DEFAULT_THRESHOLD",
    "ENGINES",
    "INTENT_NAMES",
    "Dataset",
    "DatasetError",
    "IntentParser",
    "NluResult",
    "default_dataset_path",
    "load_dataset",
    "load_intent_parser",
]


class IntentParser(Protocol):
    """What every engine offers."""

    engine: str

    def parse(self, text: str) -> NluResult: ...


def default_dataset_path() -> Path:
    """The shipped intents file: ``config/intents.yaml`` in a checkout, else the packaged copy.

    The package carries a byte-identical copy (``data/intents.yaml``, checked by a test) so an
    installed wheel works without the repository.
    """
    package_dir = Path(__file__).resolve().parent
    checkout_copy = package_dir.parents[2] / "config" / "intents.yaml"
    if checkout_copy.is_file() and (package_dir.parents[2] / "pyproject.toml").is_file():
        return checkout_copy
    return package_dir / "data" / "intents.yaml"


def load_intent_parser(
    engine: str = "builtin",
    dataset_path: str | Path | None = None,
    threshold: float | None = None,
) -> IntentParser:
    """Train the chosen engine on the intents file and return it, ready to ``parse``.

    ``threshold`` (default ``DEFAULT_THRESHOLD``) is the minimum score a command needs;
    ``engine="snips"`` raises ``snips_engine.SnipsUnavailable`` where snips-nlu cannot run.
    """
    path = Path(dataset_path) if dataset_path is not None else default_dataset_path()
    dataset = load_dataset(path)
    limit = DEFAULT_THRESHOLD if threshold is None else float(threshold)
    if engine == "builtin":
        from appliance.speech.nlu.builtin import BuiltinIntentParser

        return BuiltinIntentParser(dataset, threshold=limit)
    if engine == "snips":
        from appliance.speech.nlu.snips_engine import SnipsIntentParser

        return SnipsIntentParser(dataset, threshold=limit)
    raise ValueError(f"unknown NLU engine {engine!r}; expected one of {', '.join(ENGINES)}")
