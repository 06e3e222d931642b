"""systemd notifications (READY=1, WATCHDOG=1, STATUS=...) over ``$NOTIFY_SOCKET``.

A few lines instead of a dependency: the protocol is one datagram of ``KEY=VALUE`` lines to
a Unix socket (a leading ``@`` means the abstract namespace). Without ``$NOTIFY_SOCKET`` (not
started by systemd) every call is a no-op. A failed send is never fatal: the worst outcome
is that systemd's watchdog restarts us, which is what it is for.
"""

from __future__ import annotations

import os
import socket


class SystemdNotifier:
    def __init__(self, address: str | None = None) -> None:
        addr = os.environ.get("NOTIFY_SOCKET") if address is None else address
        if addr and addr.startswith("@"):
            addr = "\0" + addr[1:]
        self.address = addr or None
        self._sock: socket.socket | None = None
        if self.address:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            self._sock.setblocking(False)
        usec = os.environ.get("WATCHDOG_USEC", "")
        #: How often to send WATCHDOG=1: half of systemd's WatchdogSec (1 s if unset).
        self.watchdog_period_s = int(usec) / 2e6 if usec.isdigit() and int(usec) > 0 else 1.0

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def notify(self, *lines: str) -> bool:
        if self._sock is None or self.address is None:
            return False
        try:
            self._sock.sendto("\n".join(lines).encode(), self.address)
        except OSError:
            return False
        return True

    def ready(self, status: str = "") -> bool:
        return self.notify("READY=1", *([f"STATUS={status}"] if status else []))

    def watchdog(self) -> bool:
        return self.notify("WATCHDOG=1")

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={text}")

    def stopping(self) -> bool:
        return self.notify("STOPPING=1")
