"""Host side of the HIL suite.

``hil/inside/`` holds the tests that need SocketCAN; they run only inside the vcan VM, which
``hil/test_vm_suite.py`` boots once per session. On the host, pytest must not collect them
directly (they would fail for want of vcan0), so they are ignored unless we are inside the VM
or listing them for the host's parametrisation.
"""

from __future__ import annotations

import os

import pytest

from hil.suite import IN_VM_ENV, LISTING_ENV, measurements_report, unavailable_banner

collect_ignore: list[str] = []
if os.environ.get(IN_VM_ENV) != "1" and os.environ.get(LISTING_ENV) != "1":
    collect_ignore.append("inside")


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    lines = measurements_report()
    if lines:
        terminalreporter.write_sep("-", "measured inside the vcan VM")
        for line in lines:
            terminalreporter.write_line(line)
    banner = unavailable_banner()
    if banner:
        terminalreporter.write_sep("!", "HIL tests NOT RUN", red=True, bold=True)
        terminalreporter.write_line(banner, red=True, bold=True)
