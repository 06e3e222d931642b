"""The built-in parser's fitted state as a file, so the voice process starts without training.

Why: training needs scikit-learn and SciPy, whose import alone takes 2-3 s on a desktop core
and far longer on the Pi (and ~90 MB of the voice process's memory). The fitted state is
small (a lookup table, a vocabulary, idf weights, one coefficient per feature and class) and
parsing needs only plain Python, so the package ships the state fitted on its own intents
file (``data/intents.fitted.json``, written by ``python -m appliance.speech.nlu.fitted``;
a test retrains and checks it is current).

The file is used only when its key matches what would be trained: a SHA-256 over the
dataset's intents and phrases, the language resources (stop words, noise), the seed and the
file format. An edited intents file (the image keeps it on the FAT partition for the user)
therefore never runs with a stale model: the key differs and the parser trains as before.
The file is package data but is still treated as untrusted: anything malformed (wrong types,
lengths that do not agree, non-finite numbers, unknown intents) is refused with a
``FittedModelError`` and the caller trains instead.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from appliance.speech.nlu.dataset import INTENT_NAMES, Dataset
from appliance.speech.nlu.resources import LanguageResources

FORMAT = "exovoice-nlu-fitted/1"
SHIPPED_PATH: Path = Path(__file__).resolve().parent / "data" / "intents.fitted.json"
MAX_FILE_BYTES = 4 * 1024 * 1024


class FittedModelError(ValueError):
    """The fitted-model file cannot be used (missing, stale or malformed); train instead."""


class StaleFittedModel(FittedModelError):
    """A well-formed file fitted on other data (e.g. an edited intents file): expected."""


@dataclass(frozen=True)
class FittedModel:
    """Everything ``BuiltinIntentParser`` needs to parse, nothing it needs to train."""

    key: str
    lookup: dict[str, str]
    vocabulary: dict[str, int]
    idf: tuple[float, ...]
    coef_columns: tuple[tuple[float, ...], ...]
    intercept: tuple[float, ...]
    class_names: tuple[str | None, ...]

    def to_json(self) -> str:
        return json.dumps(
            {
                "format": FORMAT,
                "key": self.key,
                "lookup": self.lookup,
                "vocabulary": self.vocabulary,
                "idf": list(self.idf),
                "coef_columns": [list(c) for c in self.coef_columns],
                "intercept": list(self.intercept),
                "class_names": list(self.class_names),
            },
            sort_keys=True,
            indent=0,
        ) + "\n"


def training_key(dataset: Dataset, resources: LanguageResources, seed: int) -> str:
    """What the fitted state depends on, hashed; equal keys mean training would give this."""
    material = {
        "format": FORMAT,
        "language": dataset.language,
        "intents": {name: list(dataset.intents[name]) for name in sorted(dataset.intents)},
        "stop_words": sorted(resources.stop_words),
        "noise": list(resources.noise),
        "seed": seed,
    }
    blob = json.dumps(material, sort_keys=True, ensure_ascii=False).encode("utf-8")
    return hashlib.sha256(blob).hexdigest()


def _finite_floats(value: Any, what: str, length: int | None = None) -> tuple[float, ...]:
    if not isinstance(value, list) or (length is not None and len(value) != length):
        raise FittedModelError(f"{what}: expected a list of {length or 'some'} numbers")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise FittedModelError(f"{what}: {v!r} is not a finite number")
        out.append(float(v))
    return tuple(out)


def parse_fitted(text: str, expected_key: str) -> FittedModel:
    """Validate a fitted-model file's text; raise ``FittedModelError`` unless fully usable."""
    try:
        return _parse_fitted(text, expected_key)
    except (OverflowError, RecursionError, TypeError) as exc:
        # Huge integers (math.isfinite overflows), absurd nesting, unhashable keys.
        raise FittedModelError(f"malformed ({type(exc).__name__}: {exc})") from None


def _parse_fitted(text: str, expected_key: str) -> FittedModel:
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise FittedModelError(f"not JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise FittedModelError(f"not a {FORMAT} file")
    if data.get("key") != expected_key:
        raise StaleFittedModel("fitted on a different intents file or resources")
    names = data.get("class_names")
    if (not isinstance(names, list) or not names
            or any(n is not None and n not in INTENT_NAMES for n in names)
            or len(set(names)) != len(names)):
        raise FittedModelError("class_names: expected distinct known intents (null = none)")
    lookup = data.get("lookup")
    if not isinstance(lookup, dict) or any(
            not isinstance(k, str) or v not in INTENT_NAMES for k, v in lookup.items()):
        raise FittedModelError("lookup: expected phrase -> known intent")
    vocabulary = data.get("vocabulary")
    if not isinstance(vocabulary, dict) or any(
            not isinstance(k, str) or isinstance(v, bool) or not isinstance(v, int)
            for k, v in vocabulary.items()):
        raise FittedModelError("vocabulary: expected word -> column")
    n_features = len(vocabulary)
    if sorted(vocabulary.values()) != list(range(n_features)):
        raise FittedModelError("vocabulary: columns must be 0..n-1, each once")
    idf = _finite_floats(data.get("idf"), "idf", n_features)
    columns = data.get("coef_columns")
    if not isinstance(columns, list) or len(columns) != n_features:
        raise FittedModelError("coef_columns: expected one column per vocabulary word")
    coef = tuple(_finite_floats(c, "coef_columns", len(names)) for c in columns)
    intercept = _finite_floats(data.get("intercept"), "intercept", len(names))
    return FittedModel(key=expected_key, lookup=dict(lookup), vocabulary=dict(vocabulary),
                       idf=idf, coef_columns=coef, intercept=intercept,
                       class_names=tuple(names))


def load_fitted(path: Path, expected_key: str) -> FittedModel:
    """Read and validate ``path``; ``FittedModelError`` says why it cannot be used."""
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise FittedModelError(f"{size} bytes, more than {MAX_FILE_BYTES}")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise StaleFittedModel("no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FittedModelError(f"unreadable ({exc})") from None
    return parse_fitted(text, expected_key)


def main() -> int:
    """Retrain on the shipped intents file and write ``data/intents.fitted.json``."""
    from appliance.speech.nlu import default_dataset_path, load_dataset
    from appliance.speech.nlu.builtin import BuiltinIntentParser

    parser = BuiltinIntentParser(load_dataset(default_dataset_path()), threshold=0.5,
                                 fitted_path=None)
    SHIPPED_PATH.write_text(parser.fitted().to_json(), encoding="utf-8")
    print(f"wrote {SHIPPED_PATH} ({parser.report.n_features} features, key "
          f"{parser.fitted().key[:12]})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
