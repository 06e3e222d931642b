"""Host-side checks of the VM's parts that need no VM: module order, cpio, ELF, results."""

from __future__ import annotations

import json
import lzma
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hil.initramfs import NewcArchive, parse_modules_dep, resolve_load_order
from hil.kernel import extract_vmlinux
from hil.prerequisites import VmUnavailable, is_static_elf
from hil.suite import ProgressEcho, parse_results
from hil.vm import COMMAND_STARTED_MARKER, command_script

MODULES_DEP = """\
kernel/fs/netfs/netfs.ko:
kernel/fs/fscache/fscache.ko: kernel/fs/netfs/netfs.ko
kernel/fs/9p/9p.ko: kernel/net/9p/9pnet.ko kernel/fs/fscache/fscache.ko kernel/fs/netfs/netfs.ko
kernel/net/9p/9pnet.ko:
kernel/net/9p/9pnet_virtio.ko: kernel/net/9p/9pnet.ko kernel/drivers/virtio/virtio.ko kernel/drivers/virtio/virtio_ring.ko
kernel/drivers/virtio/virtio.ko:
kernel/drivers/virtio/virtio_ring.ko:
kernel/drivers/net/can/dev/can-dev.ko:
kernel/drivers/net/can/vcan.ko: kernel/drivers/net/can/dev/can-dev.ko
kernel/net/can/can.ko:
kernel/net/can/can-raw.ko: kernel/net/can/can.ko
"""  # noqa: E501


def test_load_order_puts_dependencies_first_and_once() -> None:
    deps = parse_modules_dep(MODULES_DEP)
    order = resolve_load_order(deps, ["9pnet_virtio", "9p", "vcan", "can-raw", "can_dev"])
    assert len(order) == len(set(order))
    for module, needs in deps.items():
        if module in order:
            for dep in needs:
                assert order.index(dep) < order.index(module), (dep, module)
    # Everything in this modules.dep is needed by the wanted five, and nothing else is loaded.
    assert set(order) == set(deps)
    assert order[-1] == "kernel/net/can/can-raw.ko"


def test_unknown_module_is_a_clear_refusal() -> None:
    with pytest.raises(VmUnavailable, match="vcan"):
        resolve_load_order(parse_modules_dep("kernel/net/can/can.ko:\n"), ["vcan"])


@pytest.mark.skipif(shutil.which("cpio") is None, reason="cpio not installed")
def test_newc_archive_is_read_by_real_cpio(tmp_path: Path) -> None:
    archive = NewcArchive()
    archive.directory("bin")
    archive.file("bin/hello", b"#!/bin/sh\necho hi\n", 0o755)
    archive.file("odd-length", b"x" * 7)
    archive.char_device("console", 5, 1)
    data = archive.finish()
    assert len(data) % 4 == 0
    listing = subprocess.run(
        ["cpio", "-itv"], input=data, capture_output=True, check=True
    ).stdout.decode()
    names = [line.split()[-1] for line in listing.splitlines()]
    assert names == ["bin", "bin/hello", "odd-length", "console"]
    assert listing.splitlines()[3].startswith("c")  # a character device
    subprocess.run(
        ["cpio", "-id", "--quiet", "bin/hello", "odd-length"],
        input=data, cwd=tmp_path, check=True,
    )  # fmt: skip
    assert (tmp_path / "bin/hello").read_bytes() == b"#!/bin/sh\necho hi\n"
    assert os.access(tmp_path / "bin/hello", os.X_OK)
    assert (tmp_path / "odd-length").read_bytes() == b"x" * 7


def test_static_elf_detection() -> None:
    assert not is_static_elf(Path(os.path.realpath(sys.executable)))
    busybox = Path("/bin/busybox")
    if busybox.is_file() and shutil.which("file"):
        described = subprocess.run(["file", "-L", str(busybox)], capture_output=True,
                                   text=True, check=False).stdout  # fmt: skip
        assert is_static_elf(busybox.resolve()) == ("statically linked" in described)
    assert not is_static_elf(Path(__file__))


def test_vmlinux_is_found_after_a_bzimage_header(tmp_path: Path) -> None:
    elf = b"\x7fELF" + os.urandom(5000)
    blob = b"MZ-setup-code\xfd7zXZ\x00not-a-stream" + lzma.compress(elf) + b"trailer"
    (tmp_path / "vmlinuz").write_bytes(blob)
    assert extract_vmlinux(tmp_path / "vmlinuz", tmp_path / "vmlinux")
    assert (tmp_path / "vmlinux").read_bytes() == elf
    (tmp_path / "plain").write_bytes(b"no kernel here")
    assert not extract_vmlinux(tmp_path / "plain", tmp_path / "none")
    assert not (tmp_path / "none").exists()


def test_command_script_quotes_arguments_and_environment(tmp_path: Path) -> None:
    out = tmp_path / "out.json"
    argv = [sys.executable, "-c",
            "import json, os, sys; json.dump([os.getcwd(), sys.argv[1:], os.environ['ODD']],"
            f" open({str(out)!r}, 'w'))",
            "a b", "$HOME", "it's", ""]  # fmt: skip
    script = tmp_path / "command.sh"
    script.write_text(command_script(argv, tmp_path, {"ODD": "x'y \"z\" $(true)"}))
    done = subprocess.run(["sh", str(script)], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    cwd, args, odd = json.loads(out.read_text())
    assert (cwd, args, odd) == (str(tmp_path), ["a b", "$HOME", "it's", ""], "x'y \"z\" $(true)")


def test_results_fold_phases_into_one_outcome() -> None:
    def rec(nodeid: str, when: str, outcome: str, detail: str = "") -> str:
        return json.dumps({"nodeid": nodeid, "when": when, "outcome": outcome,
                           "detail": detail, "duration_s": 0.5})  # fmt: skip

    lines = [
        rec("a", "setup", "passed"), rec("a", "call", "passed"), rec("a", "teardown", "passed"),
        rec("b", "setup", "passed"), rec("b", "call", "failed", "boom"),
        rec("b", "teardown", "passed"),
        rec("c", "setup", "skipped", "no sim"), rec("c", "teardown", "passed"),
        rec("d", "setup", "passed"), rec("d", "call", "passed"),
        rec("d", "teardown", "failed", "leak"),
    ]  # fmt: skip
    got = parse_results(lines)
    assert {k: v.outcome for k, v in got.items()} == {
        "a": "passed", "b": "failed", "c": "skipped", "d": "failed",
    }  # fmt: skip
    assert "boom" in got["b"].detail and "leak" in got["d"].detail
    assert got["c"].detail == "no sim"
    assert got["a"].duration_s == pytest.approx(1.5)


def test_candump_log_lines_are_decoded() -> None:
    from hil.inside.wire import parse_candump_log

    text = (
        "(1797073386.803825) vcan0 03B#0000000002\n"
        "(1797073386.815430) vcan1 048#5503FF7F80\n"
        "(1797073386.815500) vcan1 00000032#000000000000\n"
        "garbage line\n"
        "(1797073386.9) vcan1 047#\n"
    )
    frames = parse_candump_log(text)
    assert [(f.can_id, f.extended) for f in frames] == [
        (59, False), (72, False), (50, True), (71, False),
    ]  # fmt: skip
    assert frames[1].int8s == (0x55, 3, -1, 127, -128)
    assert frames[3].data == b""
    assert frames[0].t_s == pytest.approx(1797073386.803825)


def test_vm_config_changes_only_the_named_lines() -> None:
    import tomllib

    from hil.inside.appconfig import SHIPPED_CONFIG, patched_config_text

    shipped = SHIPPED_CONFIG.read_text()
    patched = patched_config_text(shipped, {"can.channel": "vcan3", "gpio.enabled": False,
                                            "runtime.socket_path": '/tmp/a "b"/s.sock'})
    a, b = tomllib.loads(shipped), tomllib.loads(patched)
    assert b["can"]["channel"] == "vcan3" and b["gpio"]["enabled"] is False
    assert b["runtime"]["socket_path"] == '/tmp/a "b"/s.sock'
    b["can"]["channel"], b["gpio"]["enabled"] = a["can"]["channel"], a["gpio"]["enabled"]
    b["runtime"]["socket_path"] = a["runtime"]["socket_path"]
    assert a == b  # nothing else changed
    assert len(patched.splitlines()) == len(shipped.splitlines())
    with pytest.raises(KeyError, match="no_such_key"):
        patched_config_text(shipped, {"can.no_such_key": 1})


def test_progress_echo_reports_boot_and_each_result_and_keeps_the_whole_log(
    tmp_path: Path,
) -> None:
    seen: list[str] = []
    log_path = tmp_path / "console.log"
    with log_path.open("w") as log:
        echo = ProgressEcho(log, seen.append, expected=2)
        echo.start()
        # Console output arrives in arbitrary pieces, lines split across writes.
        for piece in ["[    1.0] virtio: ok\n", COMMAND_STARTED_MARKER[:5],
                      COMMAND_STARTED_MARKER[5:] + "\nhil/inside/test_a.py::test_one ",
                      "PASSED   [ 50%]\n", "hil/inside/test_a.py::test_two[x] FAILED [100%]",
                      "\n", "hil/inside/test_a.py::test_two[x] ERROR\n"]:
            echo.write(piece)
        echo.flush()
        echo.finished("1 passed, 1 failed")
    assert len(seen) == 6
    assert seen[4].endswith("2/2 ERROR hil/inside/test_a.py::test_two[x]")  # not 3/2
    assert seen[5].endswith("VM powered off: 1 passed, 1 failed")
    assert "booting" in seen[0] and "2 tests" in seen[0]
    assert "booted" in seen[1]
    assert seen[2].endswith("1/2 PASSED hil/inside/test_a.py::test_one")
    assert seen[3].endswith("2/2 FAILED hil/inside/test_a.py::test_two[x]")
    assert all(line.startswith("[vcan VM 00:0") for line in seen)
    assert log_path.read_text().count("\n") == 5


def test_the_in_vm_run_log_reader_reads_what_the_writer_writes() -> None:
    """hil/inside/runlog.py is an independent reader of the run log: it must keep up with
    the writer's format (v2 added omega and r), or every in-VM motion test would time out."""
    import numpy as np

    from appliance.runtime.run_log import RunLogWriter
    from hil.inside.runlog import parse_run_log

    tick = RunLogWriter._format(("T", 1.5, "walk", False, np.arange(6.0), np.arange(6.0) + 10,
                                 1.57, 1.0))
    event = RunLogWriter._format(("E", 1.6, "accepted", "stop from voice in walk"))
    log = parse_run_log(tick + event)
    assert [(t.t_s, t.state) for t in log.ticks] == [(1.5, "walk")]
    assert log.ticks[0].meas_deg == (10.0, 11.0, 12.0, 13.0, 14.0, 15.0)
    assert log.event_kinds() == ["accepted"]
