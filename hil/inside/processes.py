"""The appliance's own processes, started inside the VM exactly as systemd would run them.

Each is ``python -m appliance.cli SUBCOMMAND ...`` from the project's venv, with its output
in a log file the test can quote on failure. Start-up is slow in the VM (Python runs ~15x
slower under software emulation), so every wait here polls for a condition with a generous
deadline instead of sleeping a fixed time.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from hil.suite import PROJECT_DIR

# A cold Python start with numpy in the VM: every 9p file read costs guest time (docs/hil.md).
START_TIMEOUT_S = 600.0
STOP_TIMEOUT_S = 20.0


def wait_or_kill(proc: subprocess.Popen[Any], timeout_s: float) -> int:
    """Wait for ``proc`` to exit after it was asked to; SIGKILL it if it has not within
    ``timeout_s``. Returns its exit code."""
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return int(proc.returncode)


class ExovoiceProcess:
    """One running ``exovoice`` subcommand with its log."""

    def __init__(self, name: str, args: Sequence[str], log_path: Path,
                 env: dict[str, str] | None = None, *, python_args: bool = False) -> None:
        self.name = name
        self.args = list(args)
        self.log_path = log_path
        self._log = log_path.open("ab")
        argv = [sys.executable, *args] if python_args else [
            sys.executable, "-m", "appliance.cli", *args]
        self.proc = subprocess.Popen(
            argv, cwd=PROJECT_DIR, stdout=self._log, stderr=subprocess.STDOUT,
            env=dict(os.environ, **(env or {})),
        )  # fmt: skip

    @classmethod
    def python(cls, name: str, args: Sequence[str], log_path: Path) -> ExovoiceProcess:
        """A plain ``python ARGS`` helper process (e.g. a heartbeat stand-in)."""
        return cls(name, args, log_path, python_args=True)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log_text(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def describe(self) -> str:
        status = "running" if self.alive() else f"exited {self.proc.returncode}"
        return f"--- {self.name} ({status}) log tail ---\n{self.log_text()[-3000:]}"

    def signal(self, sig: int) -> None:
        if self.alive():
            self.proc.send_signal(sig)

    def kill(self) -> None:
        """SIGKILL: the process gets no chance to clean up (a crash, an OOM kill)."""
        self.signal(signal.SIGKILL)
        self.proc.wait(timeout=STOP_TIMEOUT_S)
        self._log.close()

    def stop(self) -> int:
        """SIGTERM (what systemd sends), then SIGKILL if it does not exit."""
        self.signal(signal.SIGTERM)
        code = wait_or_kill(self.proc, STOP_TIMEOUT_S)
        if not self._log.closed:
            self._log.close()
        return code


def wait_for(condition: Callable[[], Any], timeout_s: float, what: str,
             poll_s: float = 0.05, watch: Sequence[ExovoiceProcess] = ()) -> Any:
    """Poll until ``condition()`` is truthy; return its value, or fail saying what and why.

    A watched process that dies while we wait ends the wait at once, with its log.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        for proc in watch:
            if not proc.alive():
                raise AssertionError(f"{proc.name} died while waiting for {what}\n"
                                     + proc.describe())
        if time.monotonic() > deadline:
            logs = "\n".join(p.describe() for p in watch)
            raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}\n{logs}")
        time.sleep(poll_s)
