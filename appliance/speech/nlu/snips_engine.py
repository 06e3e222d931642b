"""The ``snips`` engine: the real snips-nlu 0.20.2, run out of process in its own venv.

snips-nlu installs only on CPython 3.7/3.8 x86_64 (its Rust helpers have no other wheels) and
trains only with numpy < 1.24, so it cannot live in the appliance's Python 3.11 venv. It runs
in ``.venv-snips`` (``make nlu-snips-venv``, packages from PyPI pinned with hashes in
``snips_requirements.txt``), driven over a JSON-lines pipe by ``snips_worker.py``. The worker
reads the intents file with Snips' own YAML reader and the project's shipped language
resources, so nothing is downloaded. Its raw decision goes through the same acceptance rule as
the built-in engine. Where no such interpreter exists, ``SnipsUnavailable`` says why.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from appliance.speech.nlu.acceptance import AcceptanceRule
from appliance.speech.nlu.dataset import Dataset
from appliance.speech.nlu.resources import RESOURCES_DIR, load_language_resources
from appliance.speech.nlu.result import NluResult

ENGINE_NAME = "snips"
WORKER_PATH = Path(__file__).resolve().parent / "snips_worker.py"
# The repository root when running from a checkout (appliance/speech/nlu -> repo).
_REPO_ROOT = Path(__file__).resolve().parents[3]
PYTHON_ENV_VAR = "EXOVOICE_SNIPS_PYTHON"
_TRAIN_TIMEOUT_S = 120.0


class SnipsUnavailable(RuntimeError):
    """The real snips-nlu cannot run here; the message says why and how to fix it."""


def find_snips_python() -> Path:
    """The interpreter of the snips venv, or ``SnipsUnavailable`` explaining its absence."""
    configured = os.environ.get(PYTHON_ENV_VAR)
    candidate = Path(configured) if configured else _REPO_ROOT / ".venv-snips" / "bin" / "python"
    if candidate.exists():
        return candidate
    here = f"CPython {platform.python_version()} on {platform.machine()}"
    raise SnipsUnavailable(
        "engine 'snips' is unavailable: snips-nlu 0.20.2 installs only on CPython 3.7/3.8 "
        f"x86_64 with numpy < 1.24, and this process runs {here}; it runs out of process in "
        f"a venv that was not found at {candidate} (create it with `make nlu-snips-venv`, "
        f"which needs a python3.8, or set {PYTHON_ENV_VAR})"
    )


class SnipsIntentParser:
    """Trains snips-nlu on the dataset in a worker process and parses through it."""

    engine = ENGINE_NAME

    def __init__(
        self,
        dataset: Dataset,
        threshold: float,
        python: Path | None = None,
        seed: int = 0,
    ) -> None:
        if dataset.path is None:
            raise ValueError(
                "the snips engine reads the intents file itself: dataset.path is needed"
            )
        resources = load_language_resources()
        self.acceptance = AcceptanceRule.for_dataset(dataset, resources.stop_words, threshold)
        self.dataset = dataset
        self._lock = threading.Lock()
        interpreter = python or find_snips_python()
        try:
            self._process = subprocess.Popen(
                [str(interpreter), "-u", str(WORKER_PATH)],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
                encoding="utf-8",
            )
        except OSError as exc:
            raise SnipsUnavailable(f"engine 'snips': cannot start {interpreter}: {exc}") from None
        reply = self._ask(
            {
                "cmd": "train",
                "dataset_path": str(dataset.path),
                "resources_dir": str(RESOURCES_DIR),
                "seed": seed,
            }
        )
        self.train_s = float(reply["train_s"])
        self.versions: dict[str, str] = reply["versions"]

    def _ask(self, request: dict[str, Any]) -> dict[str, Any]:
        with self._lock:
            stdin, stdout = self._process.stdin, self._process.stdout
            assert stdin is not None and stdout is not None
            try:
                stdin.write(json.dumps(request) + "\n")
                stdin.flush()
                line = stdout.readline()
            except (BrokenPipeError, OSError) as exc:
                raise SnipsUnavailable(f"engine 'snips': worker died: {exc}") from None
        if not line:
            code = self._process.poll()
            raise SnipsUnavailable(
                f"engine 'snips': worker exited (status {code}); is snips-nlu installed in it?"
            )
        reply = json.loads(line)
        if not reply.get("ok"):
            raise RuntimeError(f"engine 'snips': {reply.get('error')}")
        return reply

    def decide_many(self, texts: Sequence[str]) -> list[tuple[str | None, float]]:
        """Snips' raw decisions (no acceptance rule), one round trip for all texts."""
        results = self._ask({"cmd": "parse", "texts": list(texts)})["results"]
        return [(r["intent"], float(r["probability"])) for r in results]

    def decide(self, text: str) -> tuple[str | None, float]:
        return self.decide_many([text])[0]

    def parse(self, text: str) -> NluResult:
        intent, probability = self.acceptance.apply(text, *self.decide(text))
        return NluResult(intent=intent, probability=probability, engine=self.engine)

    def close(self) -> None:
        """Stop the worker process (also done when the parser is garbage-collected)."""
        if self._process.poll() is None:
            if self._process.stdin is not None:
                self._process.stdin.close()
            try:
                self._process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()

    def __del__(self) -> None:
        process = getattr(self, "_process", None)
        if process is not None and process.poll() is None and sys is not None:
            self.close()
