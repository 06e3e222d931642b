"""Every test in ``hil/inside/``, run in ONE vcan VM per session and reported here by name.

The VM is booted by the session fixture below. When QEMU, busybox-static or the kernel
package cannot be had, the tests are skipped with a loud banner, except under ``CI=true``,
where a missing prerequisite fails them: CI installs everything the VM needs.
"""

from __future__ import annotations

import pytest

from hil import suite
from hil.prerequisites import VmUnavailable, running_under_ci

try:
    INSIDE_TESTS = suite.list_inside_tests()
    LISTING_ERROR = ""
except (RuntimeError, OSError) as exc:  # a broken inside test file must fail, not vanish
    INSIDE_TESTS = ["<collection of hil/inside>"]
    LISTING_ERROR = str(exc)


@pytest.fixture(scope="session")
def vm_suite(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> suite.SuiteRun:
    selected = [
        item.callspec.params["nodeid"]
        for item in request.session.items
        if getattr(item, "originalname", "") == "test_inside_vm" and hasattr(item, "callspec")
    ]
    if LISTING_ERROR:
        return suite.SuiteRun(None, error=LISTING_ERROR)
    if sorted(selected) == sorted(INSIDE_TESTS):
        selected = [suite.INSIDE_DIR]  # all of them: a short command line
    job_dir = tmp_path_factory.mktemp("hil-job")
    log_path = suite.PROJECT_DIR / "hil" / ".cache" / "last-vm-console.log"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    reporter = request.config.pluginmanager.getplugin("terminalreporter")
    capture = request.config.pluginmanager.getplugin("capturemanager")

    def report(line: str) -> None:
        # Past pytest's output capture, so the terminal shows the VM's progress as it happens.
        if reporter is None or capture is None:
            return
        with capture.global_and_fixture_disabled():
            reporter.write_line(line)

    expected = len(INSIDE_TESTS) if selected == [suite.INSIDE_DIR] else len(selected)
    try:
        return suite.run_suite_in_vm(selected, job_dir, log_path, report, expected)
    except VmUnavailable as exc:
        reason = str(exc)
        suite.note_unavailable(reason)
        if running_under_ci():
            pytest.fail(f"CI=true but the vcan VM is unavailable: {reason}", pytrace=False)
        pytest.skip(f"HIL VM unavailable (NOT RUN): {reason}")


@pytest.mark.hil
@pytest.mark.parametrize("nodeid", INSIDE_TESTS)
def test_inside_vm(nodeid: str, vm_suite: suite.SuiteRun) -> None:
    if vm_suite.error:
        pytest.fail(f"the VM run failed before reporting {nodeid}:\n{vm_suite.error}", False)
    outcome = vm_suite.outcomes.get(nodeid)
    if outcome is None:
        tail = vm_suite.console[-4000:]
        pytest.fail(f"{nodeid} reported no result from the VM; console tail:\n{tail}", False)
    if outcome.outcome == "skipped":
        pytest.skip(f"skipped inside the VM: {outcome.detail}")
    if outcome.outcome != "passed":
        pytest.fail(f"failed inside the VM ({outcome.duration_s:.1f} s):\n{outcome.detail}", False)


@pytest.mark.hil
def test_vm_exit_code_agrees_with_results(vm_suite: suite.SuiteRun) -> None:
    """pytest inside exits 0 exactly when nothing failed: the exit-code path works."""
    if vm_suite.error:
        pytest.fail(vm_suite.error, pytrace=False)
    assert vm_suite.outcomes, "no results came back from the VM"
    failed = [o.nodeid for o in vm_suite.outcomes.values() if o.outcome == "failed"]
    assert (vm_suite.exit_code == 0) == (not failed), (vm_suite.exit_code, failed)
    assert vm_suite.boot_s is not None and vm_suite.boot_s < vm_suite.wall_s
