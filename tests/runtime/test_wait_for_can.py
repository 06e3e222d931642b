"""A motion process started without its CAN interface waits for it (READY, watchdog, status)
instead of exiting into a systemd restart loop, and stops cleanly on SIGTERM."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path


def test_motion_waits_for_a_missing_can_interface(tmp_path: Path) -> None:
    notify_path = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(notify_path))
    sock.settimeout(30.0)
    env = dict(os.environ, NOTIFY_SOCKET=str(notify_path))
    proc = subprocess.Popen(
        [sys.executable, "-m", "appliance.cli", "motion", "--interface", "socketcan",
         "--channel", "nosuchcan0", "--no-gpio", "--socket", str(tmp_path / "intent.sock"),
         "--run-log", str(tmp_path / "run.log")],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        messages = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not any("WATCHDOG=1" in m for m in messages):
            messages.append(sock.recv(4096).decode())
        text = "\n".join(messages)
        assert "READY=1" in text
        assert "waiting for CAN interface nosuchcan0" in text
        assert "WATCHDOG=1" in text
        assert proc.poll() is None  # still running, not exiting into a restart loop
        time.sleep(3.5)  # a few more retries
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        assert "not available" in err and "Traceback" not in err
        # one line for the condition, however many retries (one a second) it took
        assert err.count("not available") == 1, err
    finally:
        if proc.poll() is None:
            proc.kill()
        sock.close()
