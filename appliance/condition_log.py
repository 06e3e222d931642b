"""Logging a condition that lasts, not each retry of it.

A device runs unattended for months with a journal capped at 48 MB: a retry loop that logs
every attempt (a missing CAN HAT once a second) rotates everything else out of the journal
within a day. A ``ConditionLog`` writes one line when the condition starts, reminders at a
growing interval (1 min, 2, 4 ... capped at 1 h) while it lasts, and one line when it ends,
with how long it lasted. The status LEDs show the condition meanwhile.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable


class ConditionLog:
    """``failing(detail)`` on every failed attempt, ``cleared()`` on success; thread-safe
    enough for one retry loop per instance (each loop owns its own)."""

    def __init__(self, logger: logging.Logger, what: str, *, first_reminder_s: float = 60.0,
                 max_reminder_s: float = 3600.0, level: int = logging.WARNING,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.logger = logger
        self.what = what
        self.first_reminder_s = first_reminder_s
        self.max_reminder_s = max_reminder_s
        self.level = level
        self.clock = clock
        self.attempts = 0
        self._since: float | None = None
        self._next_reminder = 0.0
        self._interval = first_reminder_s

    @property
    def active(self) -> bool:
        return self._since is not None

    def failing(self, detail: object) -> None:
        now = self.clock()
        self.attempts += 1
        if self._since is None:
            self._since = now
            self._interval = self.first_reminder_s
            self._next_reminder = now + self._interval
            self.logger.log(self.level, "%s: %s (retrying; next reminder in %.0f s)",
                            self.what, detail, self._interval)
            return
        if now >= self._next_reminder:
            self._interval = min(self._interval * 2.0, self.max_reminder_s)
            self._next_reminder = now + self._interval
            self.logger.log(self.level, "%s: still, for %.0f s (%d attempts): %s",
                            self.what, now - self._since, self.attempts, detail)

    def cleared(self, detail: str = "") -> None:
        if self._since is None:
            return
        lasted = self.clock() - self._since
        # At the start line's level: a journal that shows the start must show the end too
        # (the services log at WARNING).
        self.logger.log(self.level, "%s: over after %.0f s and %d attempts%s", self.what,
                        lasted, self.attempts, f" ({detail})" if detail else "")
        self._since = None
        self.attempts = 0


class DropMessages(logging.Filter):
    """Drops a library's records that start with one of ``prefixes``: for a failure that the
    caller reports itself through a ConditionLog (python-can logs an ERROR on every failed
    SocketCAN open, which is every retry)."""

    def __init__(self, *prefixes: str) -> None:
        super().__init__()
        self.prefixes = prefixes

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith(self.prefixes)


_installed: set[str] = set()


def quiet_library_retries() -> None:
    """Install the filters (once per process) for the libraries whose retries we report."""
    if "can.socketcan" not in _installed:
        logging.getLogger("can.interfaces.socketcan.socketcan").addFilter(
            DropMessages("Could not access SocketCAN device"))
        _installed.add("can.socketcan")
