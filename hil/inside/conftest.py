"""Fixtures and result reporting for the tests that run inside the vcan VM.

The tests here need a kernel with SocketCAN; the host's ``hil/test_vm_suite.py`` boots the VM
and runs them. Each test phase is appended as one JSON line to ``$EXOVOICE_HIL_RESULTS`` (on the
VM's writable job share) so the host can report every test by name.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator

import pytest

from hil.inside import vcan
from hil.suite import IN_VM_ENV, RESULTS_ENV


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    outcome = report.outcome
    detail = ""
    if report.failed:
        detail = report.longreprtext
    elif report.skipped and isinstance(report.longrepr, tuple):
        detail = str(report.longrepr[2])
    record = {
        "nodeid": report.nodeid,
        "when": report.when,
        "outcome": outcome,
        "detail": detail[-6000:],
        "duration_s": report.duration,
    }
    _append(record)


def _append(record: dict[str, object]) -> None:
    path = os.environ.get(RESULTS_ENV)
    if path:
        with open(path, "a") as fh:
            fh.write(json.dumps(record) + "\n")


@pytest.fixture
def measured(request: pytest.FixtureRequest) -> Callable[[str, float, str], None]:
    """Record a number measured in the VM; the host prints it after the run (docs/hil.md)."""

    def record(name: str, value: float, unit: str) -> None:
        print(f"measured {name}: {value:.4g} {unit}")
        _append({"metric": name, "value": value, "unit": unit, "nodeid": request.node.nodeid})

    return record


@pytest.fixture(scope="session", autouse=True)
def _inside_the_vm() -> None:
    if os.environ.get(IN_VM_ENV) != "1":
        pytest.skip("hil/inside runs only inside the vcan VM (use hil/test_vm_suite.py)")


@pytest.fixture(scope="session")
def vcan0() -> str:
    """The shared vcan0 interface, created once (modprobe vcan; ip link add; up)."""
    vcan.load_module()
    vcan.create("vcan0")
    return "vcan0"


@pytest.fixture
def fresh_vcan() -> Iterator[Callable[[], str]]:
    """A factory of private vcan interfaces, deleted after the test.

    Tests that take an interface down, or whose processes must not see another test's
    frames, get their own instead of sharing vcan0.
    """
    vcan.load_module()
    made: list[str] = []

    def make() -> str:
        name = vcan.unused_name()
        vcan.create(name)
        made.append(name)
        return name

    yield make
    for name in made:
        vcan.delete(name)
