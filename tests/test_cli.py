"""The ``exovoice`` entry point: version, help texts and the generated shell completion."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from appliance import __version__
from appliance.cli import _join_dash_values, build_parser


def _exovoice(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "appliance.cli", *argv], capture_output=True,
                          text=True, timeout=120)


def test_version_prints_the_package_version() -> None:
    proc = _exovoice("--version")
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"exovoice {__version__}"


def test_help_has_a_plain_description_and_says_how_to_run_it() -> None:
    text = _exovoice("--help").stdout
    assert "``" not in text
    assert ".venv/bin/exovoice" in " ".join(text.split())


def test_every_subcommand_has_help_and_a_description() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    helps = {c.dest: c.help for c in sub._choices_actions}  # type: ignore[attr-defined]
    for name, command in sub.choices.items():  # type: ignore[union-attr]
        assert helps.get(name), f"{name} has no one-line help"
        # reStructuredText's ``literal`` leaking from a docstring (a ```mermaid fence is fine)
        assert not re.search(r"(?<!`)``(?!`)", command.description or ""), name
    assert "mermaid" in (sub.choices["fsm-diagram"].description or "").lower()  # type: ignore[index]


@pytest.mark.parametrize("shell", ["bash", "zsh", "tcsh"])
def test_completion_is_generated_from_the_parser(shell: str) -> None:
    proc = _exovoice("completion", shell)
    assert proc.returncode == 0, proc.stderr
    for name in ("simulate", "check-config", "eval-speech", "completion"):
        assert name in proc.stdout


def test_bash_completion_is_valid_bash() -> None:
    script = _exovoice("completion", "bash").stdout
    check = subprocess.run(["bash", "-n"], input=script, text=True, capture_output=True)
    assert check.returncode == 0, check.stderr


def test_a_script_value_starting_with_a_dash_reaches_the_validator() -> None:
    assert _join_dash_values(["simulate", "--script", "-1:stand", "--duration", "5"]) == [
        "simulate", "--script=-1:stand", "--duration", "5"]
    assert _join_dash_values(["simulate", "--script", "--duration"]) == [
        "simulate", "--script", "--duration"]
