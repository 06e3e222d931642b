"""The voice process's modules do not load the evaluation or training side of ``appliance.speech``.

What runs on the device (capture, endpointing, the engines, the reading by sound) lives in
``appliance.speech``; what generates, scores and trains (eval sets, WER/IER tables, synthetic
noises, training) in its subpackages ``evaluation`` and ``training``. This keeps the first from
quietly depending on the second. Checked in a fresh interpreter, because this test process has
imported everything already.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterable

DEVICE_MODULES = (
    "appliance.runtime.voice_process",
    "appliance.speech.pipeline",
    "appliance.speech.engine_whisper",
    "appliance.speech.engine_pocketsphinx",
    "appliance.speech.engine_embedding",
    "appliance.speech.engine_vosk",
    "appliance.speech.phonetic_match",
    "appliance.speech.microphone",
    "appliance.speech.wearer_profile",
)
#: Packages whose modules generate, score or train, and never run in the voice process.
OFFLINE_PACKAGES = ("appliance.speech.evaluation", "appliance.speech.training")


def offline(loaded: set[str]) -> list[str]:
    return sorted(m for m in loaded
                  if any(m == p or m.startswith(p + ".") for p in OFFLINE_PACKAGES))


def loaded_after_importing(modules: Iterable[str]) -> set[str]:
    """Every module a fresh interpreter has loaded once it has imported ``modules``."""
    code = (
        "import importlib, json, sys\n"
        f"for m in {tuple(modules)!r}: importlib.import_module(m)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    return set(json.loads(out.stdout))


def test_device_modules_import_no_evaluation_module():
    loaded = loaded_after_importing(DEVICE_MODULES)
    assert set(DEVICE_MODULES) <= loaded  # the check itself ran
    assert not offline(loaded), offline(loaded)


def test_the_check_sees_an_evaluation_module_when_one_is_loaded():
    # The same probe over a module that does load the evaluation (its runner): the test
    # above reads the fresh interpreter's modules, it does not pass by not looking.
    loaded = loaded_after_importing(["appliance.speech.evaluation.runner"])
    assert "appliance.speech.evaluation.scoring" in offline(loaded)


ENGINE_MODULES = (
    "appliance.speech.engine_whisper",
    "appliance.speech.engine_pocketsphinx",
    "appliance.speech.engine_embedding",
    "appliance.speech.engine_fusion",
    "appliance.speech.engine_vosk",
)


def test_no_engine_imports_the_registry_or_another_engine():
    # The registry (engines.py) imports the engines; an engine importing it back, or another
    # engine, would make the import order matter again (and load every engine's libraries).
    # engine_fusion is PocketSphinx with the embedding model as a second opinion: it builds
    # on both.
    allowed = {"appliance.speech.engine_fusion": {"appliance.speech.engine_pocketsphinx",
                                                  "appliance.speech.engine_embedding"}}
    for module in ENGINE_MODULES:
        loaded = loaded_after_importing([module])
        assert module in loaded
        assert "appliance.speech.engines" not in loaded, module
        others = (set(ENGINE_MODULES) - {module} - allowed.get(module, set())) & loaded
        assert not others, (module, sorted(others))
