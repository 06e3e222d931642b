"""The Unix datagram socket that carries intents into the motion process.

Datagrams, not a stream: one message per datagram means no framing to get wrong, and a
sender that dies mid-message cannot leave half a command behind. The socket lives under
``/run/exovoice/`` (a tmpfs, gone after a power cycle) with mode 0660 and the configured
group, so only the service user and the voice process's group can write to it. There is no
network listener: the paper sent intents over UDP between two machines; here both processes
run on the same Pi.

The motion loop drains the socket without blocking, at most a bounded number of datagrams
per tick, so a flood cannot stretch a tick (the kernel's buffer drops the excess).
"""

from __future__ import annotations

import contextlib
import errno
import grp
import logging
import os
import socket
import stat
import time
from pathlib import Path

from appliance.runtime.intent_protocol import (
    FreshnessCheck,
    Message,
    MessageRejected,
    RejectionLog,
    decode_message,
    encode_message,
    make_control,
    make_intent,
)

log = logging.getLogger(__name__)

SOCKET_MODE = 0o660
#: Datagrams read per call of ``receive``; the rest wait for the next tick.
MAX_DATAGRAMS_PER_POLL = 16


class SocketSetupError(RuntimeError):
    """The intent socket cannot be created safely (path taken, permissions, group)."""


def bind_datagram_socket(path: Path, group: str) -> socket.socket:
    """A non-blocking Unix datagram socket bound at ``path``: mode 0660 from the first
    instant, group ``group`` (or our own), parent folder created 0750. A stale socket left
    by a previous run is replaced; anything else at the path is refused."""
    parent = path.parent
    if not parent.exists():
        # Group may traverse (x) to reach the socket; others get nothing.
        parent.mkdir(mode=0o750, parents=True, exist_ok=True)
    with contextlib.suppress(FileNotFoundError):
        st = path.lstat()
        if not stat.S_ISSOCK(st.st_mode):
            raise SocketSetupError(f"{path} exists and is not a socket; refusing to remove it")
        path.unlink()  # stale socket from a previous run
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    old_umask = os.umask(0o117)  # created 0660 from the first instant, no chmod race
    try:
        sock.bind(str(path))
    except OSError as exc:
        sock.close()
        raise SocketSetupError(f"cannot bind {path}: {exc.strerror}") from None
    finally:
        os.umask(old_umask)
    try:
        os.chmod(path, SOCKET_MODE)
        if group:
            gid = grp.getgrnam(group).gr_gid
            os.chown(path, -1, gid)
            # Let the group reach the socket through the directory too.
            os.chown(parent, -1, gid)
    except (OSError, KeyError) as exc:
        sock.close()
        with contextlib.suppress(OSError):
            path.unlink()
        raise SocketSetupError(f"cannot restrict {path} to group {group!r}: {exc}") from None
    sock.setblocking(False)
    # Room for a burst of messages, not for an unbounded backlog.
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 64 * 1024)
    return sock


def close_bound_socket(sock: socket.socket, path: Path) -> None:
    """Close a socket from ``bind_datagram_socket`` and remove its path (only if it is still a
    socket: never another file that took its place)."""
    sock.close()
    with contextlib.suppress(OSError):
        if stat.S_ISSOCK(path.lstat().st_mode):
            path.unlink()


class IntentServer:
    """The motion process's end: bound, permission-restricted, non-blocking."""

    def __init__(self, path: Path, *, group: str = "", max_message_bytes: int = 512,
                 max_intent_age_s: float = 1.0, min_confidence: float = 0.0) -> None:
        self.path = Path(path)
        self.max_message_bytes = max_message_bytes
        self.freshness = FreshnessCheck(max_intent_age_s, min_confidence)
        self.rejections = RejectionLog(log)
        self.accepted_count = 0
        self._sock = bind_datagram_socket(self.path, group)

    def fileno(self) -> int:
        return self._sock.fileno()

    def receive(self, now_s: float | None = None,
                max_datagrams: int = MAX_DATAGRAMS_PER_POLL) -> list[Message]:
        """Read what is waiting (never blocks); return the valid, fresh messages in order.

        Every refused datagram is counted by kind in ``self.rejections``.
        """
        out: list[Message] = []
        for _ in range(max_datagrams):
            try:
                # One byte more than allowed, so an oversize datagram is seen as oversize
                # rather than silently truncated into something valid.
                data = self._sock.recv(self.max_message_bytes + 1)
            except BlockingIOError:
                break
            except OSError as exc:  # never seen on AF_UNIX; refuse rather than crash
                log.error("intent socket: receive failed: %s", exc)
                break
            msg = self.accept_datagram(data, now_s)
            if msg is not None:
                out.append(msg)
        return out

    def accept_datagram(self, data: bytes, now_s: float | None = None) -> Message | None:
        """Validate one datagram's bytes; None (and a counted refusal) if it is not valid."""
        now = time.monotonic() if now_s is None else now_s
        try:
            msg = decode_message(data, self.max_message_bytes)
            self.freshness.check(msg, now)
        except MessageRejected as rejection:
            self.rejections.record(rejection, now)
            return None
        self.accepted_count += 1
        return msg

    def close(self) -> None:
        close_bound_socket(self._sock, self.path)

    def __enter__(self) -> IntentServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class IntentSender:
    """The sending end (voice process, ``exovoice send``). Unbound: it only ever sends."""

    def __init__(self, path: Path, source: str) -> None:
        self.path = Path(path)
        self.source = source
        self._seq = 0
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        # Never block: the kernel queues only net.unix.max_dgram_qlen (default 10) datagrams;
        # if the motion process is not reading, the sender gets BlockingIOError at once
        # instead of hanging (the voice process must keep listening for "stop").
        self._sock.setblocking(False)

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def send(self, message: Message) -> None:
        """Send one message; raises OSError if nobody is listening (ENOENT/ECONNREFUSED)
        or BlockingIOError if the listener's queue is full."""
        self._sock.sendto(encode_message(message), str(self.path))

    def send_intent(self, intent: str, confidence: float = 1.0) -> Message:
        msg = make_intent(intent, self._next_seq(), self.source, confidence)
        self.send(msg)
        return msg

    def send_control(self, kind: str) -> Message:
        msg = make_control(kind, self._next_seq(), self.source)
        self.send(msg)
        return msg

    def send_raw(self, data: bytes) -> None:
        """Send arbitrary bytes (fuzzing and tests of the refusal path)."""
        self._sock.sendto(data, str(self.path))

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> IntentSender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def describe_send_error(path: Path, exc: OSError) -> str:
    """One line for the command line when a send fails."""
    if isinstance(exc, BlockingIOError):
        return f"the motion process is not reading {path} (its queue is full)"
    if exc.errno in (errno.ENOENT, errno.ECONNREFUSED):
        return (f"no motion process is listening on {path}: start one (on the appliance: "
                "systemctl start exovoice-motion; on a bench with vcan0: exovoice sim-exo "
                "--channel vcan0 & exovoice motion --channel vcan0 --no-gpio), or pass the "
                "--socket it listens on")
    if exc.errno == errno.EACCES:
        return f"permission denied on {path} (not in the socket's group?)"
    return f"cannot send to {path}: {exc.strerror or exc}"

