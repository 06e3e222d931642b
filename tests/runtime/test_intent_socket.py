"""The intent socket: real Unix datagram sockets in a temporary directory."""

from __future__ import annotations

import json
import os
import socket
import stat
import time
from pathlib import Path

import pytest

from appliance.cli import main as cli_main
from appliance.runtime.intent_socket import IntentSender, IntentServer, SocketSetupError


@pytest.fixture
def sock_path(tmp_path: Path) -> Path:
    return tmp_path / "run" / "intent.sock"


def test_socket_is_created_0660_in_a_private_directory(sock_path: Path) -> None:
    with IntentServer(sock_path):
        st = sock_path.stat()
        assert stat.S_ISSOCK(st.st_mode)
        assert stat.S_IMODE(st.st_mode) == 0o660
        assert stat.S_IMODE(sock_path.parent.stat().st_mode) & 0o007 == 0
    assert not sock_path.exists()  # removed on close


def test_stale_socket_is_replaced_but_a_regular_file_is_not(sock_path: Path) -> None:
    sock_path.parent.mkdir(parents=True)
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    stale.bind(str(sock_path))
    stale.close()
    with IntentServer(sock_path):
        pass
    sock_path.write_text("not a socket")
    with pytest.raises(SocketSetupError, match="not a socket"):
        IntentServer(sock_path)
    assert sock_path.read_text() == "not a socket"


def test_intents_and_control_messages_arrive_in_order(sock_path: Path) -> None:
    with IntentServer(sock_path) as server, IntentSender(sock_path, "voice") as sender:
        sender.send_intent("stand", 0.8)
        sender.send_control("heartbeat")
        sender.send_intent("walk", 0.9)
        sender.send_control("reset")
        got = server.receive()
    assert [(m.type, m.intent) for m in got] == [
        ("intent", "stand"), ("heartbeat", None), ("intent", "walk"), ("reset", None)]
    assert server.accepted_count == 4
    assert server.rejections.total == 0


def test_receive_never_blocks_and_is_bounded(sock_path: Path) -> None:
    with IntentServer(sock_path) as server, IntentSender(sock_path, "voice") as sender:
        t0 = time.perf_counter()
        assert server.receive() == []
        assert time.perf_counter() - t0 < 0.05
        sent = 0
        for _ in range(8):
            sender.send_control("heartbeat")
            sent += 1
            time.sleep(0.0005)  # distinct monotonic stamps
        first = server.receive(max_datagrams=3)
        assert len(first) == 3
        rest = server.receive(max_datagrams=100)
        assert len(rest) == sent - 3


def test_sender_never_blocks_on_a_full_queue(sock_path: Path) -> None:
    with IntentServer(sock_path) as server, IntentSender(sock_path, "voice") as sender:
        t0 = time.perf_counter()
        with pytest.raises(BlockingIOError):
            for _ in range(10_000):
                sender.send_control("heartbeat")
        assert time.perf_counter() - t0 < 1.0
        assert server.receive(max_datagrams=1000)


def test_oversize_datagram_is_refused_not_truncated(sock_path: Path) -> None:
    with IntentServer(sock_path, max_message_bytes=256) as server, \
            IntentSender(sock_path, "voice") as sender:
        body = {"v": 1, "type": "intent", "intent": "walk", "seq": 1, "t": time.monotonic(),
                "confidence": 1.0, "source": "voice"}
        valid = json.dumps(body).encode()
        sender.send_raw(valid + b" " * (300 - len(valid)))  # valid JSON prefix, too long
        assert server.receive() == []
        assert server.rejections.counts == {"oversize": 1}


def test_stale_intent_is_refused(sock_path: Path) -> None:
    with IntentServer(sock_path, max_intent_age_s=0.2) as server, \
            IntentSender(sock_path, "voice") as sender:
        sender.send_intent("walk")
        time.sleep(0.3)
        assert server.receive() == []
        assert server.rejections.counts == {"stale": 1}


def test_group_is_applied(sock_path: Path) -> None:
    import grp

    group = next((g for g in ("daemon", "nogroup", "users") if _group_exists(g)), None)
    if group is None or os.geteuid() != 0:
        pytest.skip("needs root and a spare group to chown the socket")
    with IntentServer(sock_path, group=group):
        assert sock_path.stat().st_gid == grp.getgrnam(group).gr_gid


def _group_exists(name: str) -> bool:
    import grp

    try:
        grp.getgrnam(name)
    except KeyError:
        return False
    return True


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to switch to another user")
def test_a_user_outside_the_group_cannot_write(sock_path: Path) -> None:
    with IntentServer(sock_path) as server:
        os.chmod(sock_path.parent, 0o755)  # even with the directory open, the socket is not
        pid = os.fork()
        if pid == 0:  # child: become nobody and try to send
            code = 3
            try:
                os.setgid(65534)
                os.setuid(65534)
                s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                s.sendto(b'{"v":1}', str(sock_path))
                code = 0
            except PermissionError:
                code = 1
            finally:
                os._exit(code)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 1, "nobody could write to the socket"
        assert server.receive() == []


def test_cli_send_and_reset(sock_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with IntentServer(sock_path) as server:
        assert cli_main(["send", "walk", "--socket", str(sock_path)]) == 0
        time.sleep(0.002)
        assert cli_main(["reset", "--socket", str(sock_path)]) == 0
        got = server.receive()
    assert [(m.type, m.intent, m.source) for m in got] == [
        ("intent", "walk", "caregiver"), ("reset", None, "caregiver")]
    assert "sent walk" in capsys.readouterr().out


def test_cli_send_without_listener_is_one_line_error(
    sock_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli_main(["send", "stop", "--socket", str(sock_path)]) == 2
    err = capsys.readouterr().err
    assert "no motion process is listening" in err
    assert "systemctl start exovoice-motion" in err and "exovoice motion" in err  # how to
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
