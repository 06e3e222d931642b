"""Shared helpers for the image checks: a missing system tool skips loudly on a developer
machine but fails under CI (CI=true), where .ci/run installs it."""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parents[2]
IMAGE_DIR = REPO / "image"
UDEV_DIR = REPO / "udev"


def require_tool(name: str, why: str) -> str:
    path = shutil.which(name)
    if path is None:
        message = f"{name} not found ({why}); .ci/run installs it"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(f"!!! SKIPPED: {message}")
    return path


def require_root(why: str) -> None:
    if os.geteuid() != 0:
        message = f"needs root ({why})"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(f"!!! SKIPPED: {message}")


def load_image_module(name: str) -> ModuleType:
    """Import a helper script from image/ (not a package: it runs as a build-time script)."""
    spec = importlib.util.spec_from_file_location(f"exovoice_image_{name}",
                                                  IMAGE_DIR / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module
