"""Run the in-VM HIL pytest suite from the host, in one VM, and bring back per-test results.

Why this shape: booting the VM costs seconds and Python is much slower inside, so the
session boots exactly one VM, which runs ``pytest hil/inside``. A small plugin inside
(``hil/inside/conftest.py``) appends one JSON line per test phase to a file on the writable
job share; the host turns each line back into a pass, failure or skip of its own test with
the same id, so ``make test`` shows every HIL test by name.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

IN_VM_ENV = "EXOVOICE_IN_VM"  # "1" inside the guest (set by hil.vm)
LISTING_ENV = "EXOVOICE_HIL_LIST"  # "1" while the host lists the inside tests
RESULTS_ENV = "EXOVOICE_HIL_RESULTS"  # path of the JSON-lines results file (inside)
INSIDE_DIR = "hil/inside"
PROJECT_DIR = Path(__file__).resolve().parents[1]
# Whole-suite budget inside the VM (CI has 90 min for everything; HIL aims at ~10 min).
SUITE_TIMEOUT_S = 1800.0

_unavailable_reason: list[str] = []


def note_unavailable(reason: str) -> None:
    """Remember why the VM could not run, for the end-of-session banner."""
    if reason not in _unavailable_reason:
        _unavailable_reason.append(reason)


def unavailable_banner() -> str:
    if not _unavailable_reason:
        return ""
    return (
        "The vcan VM could not run, so every HIL test was skipped: "
        + "; ".join(_unavailable_reason)
        + ". Install qemu-system-x86 busybox-static kmod (and let apt fetch the kernel), "
        "or run under CI=true to make this a failure."
    )


def list_inside_tests() -> list[str]:
    """Node ids of the in-VM tests, collected on the host (importing them needs no vcan)."""
    env = dict(os.environ, **{LISTING_ENV: "1"})
    env.pop(IN_VM_ENV, None)
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
         INSIDE_DIR],
        cwd=PROJECT_DIR, env=env, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    ids = [line.strip() for line in done.stdout.splitlines() if "::" in line]
    if done.returncode != 0 or not ids:
        raise RuntimeError(
            f"collecting {INSIDE_DIR} failed (exit {done.returncode}):\n"
            + (done.stdout + done.stderr)[-3000:]
        )
    return ids


@dataclass(frozen=True)
class InsideOutcome:
    """One in-VM test: its outcome and, for failures and skips, the text pytest printed."""

    nodeid: str
    outcome: str  # "passed", "failed" or "skipped"
    detail: str
    duration_s: float


@dataclass(frozen=True)
class Measurement:
    """A number a test measured inside the VM (latency, rate), printed after the run."""

    name: str
    value: float
    unit: str
    nodeid: str


@dataclass
class SuiteRun:
    exit_code: int | None
    outcomes: dict[str, InsideOutcome] = field(default_factory=dict)
    measurements: list[Measurement] = field(default_factory=list)
    console: str = ""
    boot_s: float | None = None
    wall_s: float = 0.0
    error: str = ""


def parse_results(lines: Iterable[str]) -> dict[str, InsideOutcome]:
    """Fold per-phase records (setup/call/teardown) into one outcome per test.

    A failure in any phase fails the test; a skip in setup skips it; otherwise it passed.
    """
    merged: dict[str, InsideOutcome] = {}
    for line in lines:
        line = line.strip()
        if not line:
            continue
        rec = json.loads(line)
        if "metric" in rec:
            continue
        nodeid, outcome = rec["nodeid"], rec["outcome"]
        detail, duration = rec.get("detail", ""), float(rec.get("duration_s", 0.0))
        prev = merged.get(nodeid)
        if prev is None:
            merged[nodeid] = InsideOutcome(nodeid, outcome, detail, duration)
            continue
        if prev.outcome == "failed":
            new_outcome, new_detail = prev.outcome, prev.detail
        elif outcome == "failed":
            new_outcome, new_detail = "failed", f"[{rec.get('when', '?')}] {detail}"
        elif outcome == "skipped" or prev.outcome == "skipped":
            new_outcome = "skipped"
            new_detail = prev.detail if prev.outcome == "skipped" else detail
        else:
            new_outcome, new_detail = "passed", ""
        merged[nodeid] = InsideOutcome(nodeid, new_outcome, new_detail, prev.duration_s + duration)
    return merged


def parse_measurements(lines: Iterable[str]) -> list[Measurement]:
    out = []
    for line in lines:
        if line.strip():
            rec = json.loads(line)
            if "metric" in rec:
                out.append(Measurement(rec["metric"], float(rec["value"]), rec["unit"],
                                       rec.get("nodeid", "")))
    return out


_measurements: list[Measurement] = []


def note_measurements(items: Iterable[Measurement]) -> None:
    _measurements.extend(items)


def measurements_report() -> list[str]:
    return [f"{m.name}: {m.value:.4g} {m.unit}   ({m.nodeid})" for m in _measurements]


# One line of ``pytest -v`` inside the guest: "hil/inside/test_x.py::test_y PASSED  [ 10%]".
_VERBOSE_RESULT = re.compile(r"(hil/inside/\S+::\S+) (PASSED|FAILED|SKIPPED|ERROR|XFAIL|XPASS)")


class ProgressEcho:
    """The console log file, plus one progress line per VM phase and per finished test.

    Why: the whole VM suite takes most of ``make test``'s time; without this the terminal
    shows nothing for a quarter of an hour while the console goes only to the log file.
    ``report`` receives each progress line (the fixture prints it past pytest's capture).
    """

    def __init__(self, log: TextIO, report: Callable[[str], None], expected: int) -> None:
        self._log = log
        self._report = report
        self._expected = expected
        self._started = time.monotonic()
        self._pending = ""
        self._booted = False
        self._seen: set[str] = set()
        self.done = 0

    def _say(self, text: str) -> None:
        elapsed = int(time.monotonic() - self._started)
        self._report(f"[vcan VM {elapsed // 60:02d}:{elapsed % 60:02d}] {text}")

    def start(self) -> None:
        self._say(f"booting the VM under QEMU, then {self._expected} tests inside it "
                  f"(console log: {self._log.name})")

    def finished(self, summary: str) -> None:
        self._say(f"VM powered off: {summary}")

    def write(self, text: str) -> int:
        self._log.write(text)
        self._pending += text
        *lines, self._pending = self._pending.split("\n")
        for line in lines:
            self._line(line)
        return len(text)

    def flush(self) -> None:
        self._log.flush()

    def _line(self, line: str) -> None:
        from hil.vm import COMMAND_STARTED_MARKER

        if not self._booted and COMMAND_STARTED_MARKER in line:
            self._booted = True
            self._say("booted; the tests are running")
            return
        match = _VERBOSE_RESULT.search(line)
        if match:
            nodeid = match.group(1)
            if nodeid not in self._seen:  # a teardown ERROR after FAILED is the same test
                self._seen.add(nodeid)
                self.done += 1
            self._say(f"{self.done}/{self._expected} {match.group(2)} {nodeid}")


def run_suite_in_vm(selected: Sequence[str], job_dir: Path, log_path: Path,
                    report: Callable[[str], None] | None = None,
                    expected: int = 0) -> SuiteRun:
    """Boot one VM and run the selected in-VM tests; never raises for a VM that misbehaves."""
    from hil.vm import VmError, VmSettings, prepare, run_in_vm

    results = job_dir / "results.jsonl"
    results.unlink(missing_ok=True)
    argv = [
        sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-v", "-rfEs",
        "-o", "addopts=", "--rootdir", str(PROJECT_DIR), *selected,
    ]  # fmt: skip
    vm = prepare()
    log = log_path.open("w")
    echo = ProgressEcho(log, report or (lambda _line: None), expected)
    echo.start()
    try:
        started = time.monotonic()
        result = run_in_vm(
            argv,
            vm=vm,
            cwd=PROJECT_DIR,
            env={RESULTS_ENV: str(results)},
            settings=VmSettings(timeout_s=SUITE_TIMEOUT_S),
            job_dir=job_dir,
            echo=echo,  # type: ignore[arg-type]  # file-like: write and flush
        )
    except VmError as exc:
        return SuiteRun(None, error=str(exc), wall_s=time.monotonic() - started)
    finally:
        log.close()
    lines = results.read_text().splitlines() if results.is_file() else []
    run = SuiteRun(result.exit_code, parse_results(lines), parse_measurements(lines),
                   result.console, result.boot_s, result.wall_s)
    outcomes = [o.outcome for o in run.outcomes.values()]
    echo.finished(", ".join(f"{outcomes.count(k)} {k}" for k in ("passed", "failed", "skipped")
                            if outcomes.count(k)) or "no results")
    if result.boot_s is not None:
        run.measurements.insert(0, Measurement("vm boot to command", result.boot_s, "s", ""))
    run.measurements.append(Measurement("vm total (boot + suite)", result.wall_s, "s", ""))
    note_measurements(run.measurements)
    return run
