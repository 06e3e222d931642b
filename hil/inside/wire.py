"""What is on the bus, read with can-utils' ``candump`` and decoded here from the H3 facts.

The HIL checks decode frames independently of ``appliance.can.h3_protocol`` (straight from
``shared/reference/exo-h3-can.md``), so an encoding mistake there cannot hide itself here.
"""

from __future__ import annotations

import contextlib
import re
import signal
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from hil.inside.processes import wait_or_kill

# Host -> exoskeleton
CONTROL_TYPE = 71
POSITION_SETPOINT = 72
MIN_ANGLES = 75
MAX_ANGLES = 80
COMMUNICATION_MODE = 85
HOST_IDS = frozenset({70, 71, 72, 73, 74, 75, 76, 80, 81, 82, 83, 84, 85})
# Exoskeleton -> host (high resolution)
RIGHT_ANGLE, LEFT_ANGLE, STATUS = 50, 51, 59
FEEDBACK_IDS = frozenset(range(50, 60))

HOLD = 5  # control type "motor stopped"
LIMP = 0  # control type "motor disabled"
POSITION = 1

# candump -L:  (1797073386.803825) vcan0 03B#0000000002 30
_LINE = re.compile(r"^\((\d+\.\d+)\)\s+(\S+)\s+([0-9A-Fa-f]+)#(R?)([0-9A-Fa-f]*)")


@dataclass(frozen=True)
class WireFrame:
    t_s: float  # kernel receive timestamp (CLOCK_REALTIME, as candump prints it)
    can_id: int
    extended: bool
    data: bytes

    @property
    def int8s(self) -> tuple[int, ...]:
        return tuple(b - 256 if b > 127 else b for b in self.data)


def parse_candump_log(text: str) -> list[WireFrame]:
    frames = []
    for line in text.splitlines():
        m = _LINE.match(line.strip())
        if not m:
            continue
        ident = m.group(3)
        frames.append(
            WireFrame(float(m.group(1)), int(ident, 16), len(ident) > 3, bytes.fromhex(m.group(5)))
        )
    return frames


class Candump:
    """``candump -L CHANNEL`` running in the background, logging to a file.

    ``frames()`` parses only what was appended since the last call: the tests poll it while
    100 Hz traffic accumulates, and re-reading the whole log each time would cost the VM's
    single CPU more than the processes under test.
    """

    def __init__(self, channel: str, log_path: Path) -> None:
        self.channel = channel
        self.log_path = log_path
        self._fh = log_path.open("w")
        self._frames: list[WireFrame] = []
        self._offset = 0
        self._partial = b""
        self._stopped = False
        self._start()

    def _start(self) -> None:
        self._proc = subprocess.Popen(
            ["candump", "-L", self.channel], stdout=self._fh, stderr=subprocess.STDOUT
        )
        time.sleep(0.2)  # let it bind before anything is sent

    def restart(self) -> None:
        """candump exits when its interface goes down ("Network is down"): start it again."""
        if self._proc.poll() is None:
            return
        self._start()

    def frames(self) -> list[WireFrame]:
        """Every frame captured so far (the same list object grows; do not modify it).

        Fails if candump has died: a silent capture would make "no bad frame seen" vacuous.
        """
        if not self._stopped and self._proc.poll() is not None:
            raise AssertionError(f"candump on {self.channel} exited ({self._proc.returncode}):"
                                 f" {self.log_path.read_text(errors='replace')[-300:]}")
        with self.log_path.open("rb") as fh:
            fh.seek(self._offset)
            chunk = fh.read()
        self._offset += len(chunk)
        data = self._partial + chunk
        cut = data.rfind(b"\n") + 1
        self._partial = data[cut:]
        if cut:
            self._frames.extend(parse_candump_log(data[:cut].decode(errors="replace")))
        return self._frames

    def count(self) -> int:
        return len(self.frames())

    def stop(self) -> list[WireFrame]:
        self._stopped = True
        if self._proc.poll() is None:
            self._proc.send_signal(signal.SIGINT)
            wait_or_kill(self._proc, 5.0)
        self._fh.close()
        return self.frames()


@contextlib.contextmanager
def candump(channel: str, log_path: Path) -> Iterator[Candump]:
    dump = Candump(channel, log_path)
    try:
        yield dump
    finally:
        dump.stop()


def cansend(channel: str, can_id: int, data: bytes) -> None:
    """Send one frame with can-utils' ``cansend`` (what a person would type)."""
    frame = f"{can_id:03X}#{data.hex().upper()}"
    subprocess.run(["cansend", channel, frame], check=True, timeout=30)


def bursts(frames: list[WireFrame]) -> list[list[WireFrame]]:
    """Group exoskeleton feedback into bursts, each closed by a status frame (59)."""
    out: list[list[WireFrame]] = []
    current: list[WireFrame] = []
    for f in frames:
        if f.can_id in FEEDBACK_IDS and not f.extended:
            current.append(f)
            if f.can_id == STATUS:
                out.append(current)
                current = []
    return out

