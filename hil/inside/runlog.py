"""Reading the motion process's run log (format in ``appliance/runtime/run_log.py``).

Tab separated: ``T t_s state hold cmd x6 meas x6`` per tick, ``E t_s kind text`` per event.
Parsed here from the documented format, leniently: a torn last line (the writer flushes
once a second) is skipped, not an error.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class TickRecord:
    t_s: float
    state: str
    hold: bool
    cmd_deg: tuple[float, ...]
    meas_deg: tuple[float, ...]


@dataclass(frozen=True)
class EventRecord:
    t_s: float
    kind: str
    text: str


@dataclass(frozen=True)
class RunLog:
    ticks: list[TickRecord]
    events: list[EventRecord]

    def states(self) -> list[str]:
        """The sequence of states, consecutive repeats collapsed."""
        out: list[str] = []
        for t in self.ticks:
            if not out or out[-1] != t.state:
                out.append(t.state)
        return out

    def last_state(self) -> str:
        return self.ticks[-1].state if self.ticks else ""

    def event_kinds(self) -> list[str]:
        return [e.kind for e in self.events]


def _truthy(text: str) -> bool:
    return text.strip().lower() in {"1", "true", "yes", "hold"}


def parse_run_log(text: str) -> RunLog:
    ticks, events = [], []
    for line in text.splitlines():
        parts = line.rstrip("\n").split("\t")
        try:
            # v2 lines add omega and r after the angles (18 fields); v1 lines have 16
            if parts[0] == "T" and len(parts) in (16, 18):
                ticks.append(TickRecord(float(parts[1]), parts[2], _truthy(parts[3]),
                                        tuple(float(v) for v in parts[4:10]),
                                        tuple(float(v) for v in parts[10:16])))  # fmt: skip
            elif parts[0] == "E" and len(parts) >= 4:
                events.append(EventRecord(float(parts[1]), parts[2], "\t".join(parts[3:])))
        except ValueError:
            continue
    return RunLog(ticks, events)


def read_run_log(path: Path) -> RunLog:
    """The log and its rotated predecessors (``run.log.1`` ...), oldest first."""
    files = sorted(path.parent.glob(path.name + ".*"), key=lambda p: -int(p.suffix[1:])
                   if p.suffix[1:].isdigit() else 0)  # fmt: skip
    text = "".join(p.read_text(errors="replace") for p in [*files, path] if p.exists())
    return parse_run_log(text)


class RunLogFollower:
    """Reads a growing run log incrementally (the tests poll it while the loop appends)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._offset = 0
        self._partial = ""
        self.log = RunLog([], [])

    def read(self) -> RunLog:
        try:
            with self.path.open("r", encoding="utf-8", errors="replace") as fh:
                fh.seek(self._offset)
                chunk = fh.read()
                self._offset = fh.tell()
        except FileNotFoundError:
            return self.log
        data = self._partial + chunk
        cut = data.rfind("\n") + 1
        self._partial = data[cut:]
        if cut:
            new = parse_run_log(data[:cut])
            self.log.ticks.extend(new.ticks)
            self.log.events.extend(new.events)
        return self.log
