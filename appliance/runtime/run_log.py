"""The run log: every tick's commanded and measured angles and state, and every event
(intent heard, accepted or refused, fault, e-stop, reset), appended to a text file.

The loop only appends a tuple to a bounded in-memory queue; a normal-priority writer thread
formats, writes, flushes and fsyncs at least every ``flush_period_s`` (a power cut loses at
most that much) and rotates the file by size, so the loop never waits for an SD card. If the
writer ever falls behind by more than the queue holds, the oldest records are dropped and
counted rather than growing memory.

Format (tab separated, one record per line; angles in degrees, 0 = upright)::

    # exovoice run log v2 joints=rh,rk,ra,lh,lk,la
    T  t_s  state  hold  cmd_rh .. cmd_la  meas_rh .. meas_la  omega_rad_s  r
    E  t_s  kind  text

v1 files (no omega and r: the CPG's frequency and amplitude scale) are still read.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import os
import threading
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from appliance.motion.joints import JOINTS

log = logging.getLogger(__name__)

HEADER = "# exovoice run log v2 joints=" + ",".join(JOINTS)
#: About a minute of ticks.
QUEUE_RECORDS = 6000


class RunLogWriter:
    def __init__(self, path: Path, *, max_bytes: int, backups: int,
                 flush_period_s: float = 1.0) -> None:
        self.path = Path(path)
        self.max_bytes = max_bytes
        self.backups = backups
        self.flush_period_s = flush_period_s
        self.dropped = 0
        self.records_written = 0
        self._queue: collections.deque[tuple[object, ...]] = collections.deque()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self._open()
        self._thread = threading.Thread(target=self._run, name="run-log", daemon=True)
        self._thread.start()

    def _open(self) -> TextIO:
        new = not self.path.exists() or self.path.stat().st_size == 0
        fh = self.path.open("a", encoding="utf-8", buffering=256 * 1024)
        if new:
            fh.write(HEADER + "\n")
        return fh

    # -- called from the loop: O(1), no I/O --------------------------------------------------
    def tick(self, t_s: float, state: str, hold: bool, q_cmd_deg: np.ndarray,
             q_meas_deg: np.ndarray, omega_rad_s: float, r: float) -> None:
        self._put(("T", t_s, state, hold, q_cmd_deg.copy(), q_meas_deg.copy(), omega_rad_s, r))

    def event(self, t_s: float, kind: str, text: str) -> None:
        self._put(("E", t_s, kind, text.replace("\t", " ").replace("\n", " ")))

    def _put(self, record: tuple[object, ...]) -> None:
        if len(self._queue) >= QUEUE_RECORDS:
            self._queue.popleft()
            self.dropped += 1
        self._queue.append(record)

    # -- writer thread ---------------------------------------------------------------------
    @staticmethod
    def _format(rec: tuple[object, ...]) -> str:
        if rec[0] == "T":
            _, t, state, hold, cmd, meas, omega, r = rec
            nums = "\t".join(f"{v:.3f}" for v in (*cmd, *meas))  # type: ignore[misc]
            return (f"T\t{t:.3f}\t{state}\t{int(bool(hold))}\t{nums}\t{omega:.4f}\t{r:.4f}\n")
        _, t, kind, text = rec
        return f"E\t{t:.3f}\t{kind}\t{text}\n"

    def _drain(self) -> None:
        lines = []
        while self._queue:
            lines.append(self._format(self._queue.popleft()))
        if not lines:
            return
        try:
            self._file.write("".join(lines))
            self._file.flush()
            os.fsync(self._file.fileno())
            self.records_written += len(lines)
            if self._file.tell() >= self.max_bytes:
                self._rotate()
        except OSError as exc:  # a full or failing SD card must not stop the motion loop
            log.error("run log: write failed: %s (records are being lost)", exc)

    def _rotate(self) -> None:
        self._file.close()
        for i in range(self.backups - 1, 0, -1):
            src = self.path.with_name(f"{self.path.name}.{i}")
            if src.exists():
                src.replace(self.path.with_name(f"{self.path.name}.{i + 1}"))
        self.path.replace(self.path.with_name(f"{self.path.name}.1"))
        self._file = self._open()

    def _run(self) -> None:
        from appliance.runtime.realtime import try_thread_priority

        try_thread_priority(1)  # lowest real-time priority: never ahead of the loop
        while not self._stop.is_set():
            self._stop.wait(self.flush_period_s * 0.5)
            self._drain()
        self._drain()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        with contextlib.suppress(OSError):
            self._file.close()


@dataclass
class RunLogData:
    t_s: np.ndarray
    state: list[str]
    hold: np.ndarray
    q_cmd_deg: np.ndarray
    q_meas_deg: np.ndarray
    events: list[tuple[float, str, str]] = field(default_factory=list)
    omega_rad_s: np.ndarray | None = None  # None: a v1 log, which has no CPG values
    r: np.ndarray | None = None


def read_run_log(paths: Iterable[Path]) -> RunLogData:
    """Parse one or more run-log files (oldest first); malformed lines are skipped."""
    t: list[float] = []
    state: list[str] = []
    hold: list[bool] = []
    cmd: list[list[float]] = []
    meas: list[list[float]] = []
    cpg: list[list[float]] = []
    events: list[tuple[float, str, str]] = []
    n = len(JOINTS)
    for path in paths:
        with Path(path).open(encoding="utf-8", errors="replace") as fh:
            for line in fh:
                parts = line.rstrip("\n").split("\t")
                try:
                    if parts[0] == "T" and len(parts) in (4 + 2 * n, 6 + 2 * n):
                        values = [float(v) for v in parts[4:]]
                        speed = values[2 * n:] or [float("nan"), float("nan")]
                        t.append(float(parts[1]))
                        state.append(parts[2])
                        hold.append(parts[3] == "1")
                        cmd.append(values[:n])
                        meas.append(values[n:2 * n])
                        cpg.append(speed)
                    elif parts[0] == "E" and len(parts) >= 4:
                        events.append((float(parts[1]), parts[2], "\t".join(parts[3:])))
                except ValueError:
                    continue
    shape = (len(t), n)
    cpg_values = np.array(cpg, dtype=float).reshape((len(t), 2))
    # Per row: a v1 file, or a v2 line torn by a power cut, has NaN here (a gap in the
    # figure), without hiding the rows that have the values.
    has_speed = bool(np.isfinite(cpg_values).any())
    return RunLogData(np.array(t), state, np.array(hold, dtype=bool),
                      np.array(cmd, dtype=float).reshape(shape),
                      np.array(meas, dtype=float).reshape(shape), events,
                      cpg_values[:, 0] if has_speed else None,
                      cpg_values[:, 1] if has_speed else None)


def plot_run_log(paths: Iterable[Path], out: Path, title: str = "") -> RunLogData:
    """The session figure (``appliance.motion.plot``) from a run log: commanded and measured
    angles, state bands, every intent accepted or refused, safety events, omega and r."""
    from appliance.motion.plot import PlotEvent, plot_run

    data = read_run_log(paths)
    if data.t_s.size == 0:
        raise ValueError("the run log has no tick records")
    events = [PlotEvent(t, text.split(" ", 1)[0], refused=kind == "refused")
              for t, kind, text in data.events if kind in ("accepted", "refused")]
    events += [PlotEvent(t, kind) for t, kind, _ in data.events
               if kind in ("estop", "fault", "reset", "voice_lost")]
    plot_run(data.t_s, data.q_cmd_deg, data.q_meas_deg, sorted(events, key=lambda e: e.t_s),
             out, title=title, states=data.state, omega_rad_s=data.omega_rad_s, r=data.r,
             desired_label="commanded")
    return data
