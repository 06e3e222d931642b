"""End to end on SocketCAN: recorded commands -> ``exovoice voice`` -> socket -> ``exovoice
motion`` -> vcan -> ``exovoice sim-exo``: the three appliance processes, nothing stood in.

The voice process is the real one (RNNoise, PocketSphinx with the shipped model and grammar,
wake word, the built-in NLU) reading the shipped demo recordings through ``--wav-stdin``, one
file at a time, as the demo drives it; its heartbeat is its own. The test waits for the motion
state each command leads to before feeding the next file, as a wearer waits for the
exoskeleton. Slow in the VM (a cold start of the speech stack), so one pass through the
commands only.
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from hil.inside.processes import START_TIMEOUT_S, wait_for, wait_or_kill
from hil.inside.rig import Rig
from hil.inside.test_motion_process import assert_setpoints_safe, frames_between
from hil.suite import PROJECT_DIR

DEMO_WAVS = PROJECT_DIR / "appliance" / "speech" / "data" / "demo"
#: (recording, the intent it must be heard as, the state the legs must reach)
SCRIPT = (
    ("02_stand.wav", "stand", {"stand"}),
    ("03_walk.wav", "walk", {"walk"}),
    ("06_stop.wav", "stop", {"stand"}),
    ("07_sit.wav", "sit", {"sit"}),
)


class VoiceProcess:
    """``exovoice voice --wav-stdin``: one path in, JSON lines out, ``{}`` after each file."""

    def __init__(self, config: Path, socket_path: Path, log_path: Path) -> None:
        self._log = log_path.open("ab")
        self.log_path = log_path
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "appliance.cli", "voice", "--config", str(config),
             "--socket", str(socket_path), "--wav-stdin"],
            cwd=PROJECT_DIR, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log,
            text=True)  # fmt: skip
        # Lines arrive through a thread so a stuck voice process fails the test by a
        # deadline, with its log, instead of hanging the whole VM run.
        self._lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True, name="voice-stdout").start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._lines.put(line)
        self._lines.put("")  # end of output

    def hear(self, wav: Path, timeout_s: float = START_TIMEOUT_S) -> list[dict[str, object]]:
        assert self.proc.stdin is not None
        self.proc.stdin.write(f"{wav}\n")
        self.proc.stdin.flush()
        heard: list[dict[str, object]] = []
        while True:
            try:
                line = self._lines.get(timeout=timeout_s)
            except queue.Empty:
                raise AssertionError(f"voice process silent for {timeout_s:.0f} s on {wav.name}:"
                                     "\n" + self.log_path.read_text(errors="replace")[-3000:]
                                     ) from None
            if not line:
                raise AssertionError("voice process ended early:\n"
                                     + self.log_path.read_text(errors="replace")[-3000:])
            record = json.loads(line)
            if not record:
                return heard
            heard.append(record)

    def stop(self) -> int:
        if self.proc.stdin is not None:
            self.proc.stdin.close()  # end of input: the voice process exits by itself
        code = wait_or_kill(self.proc, 60.0)
        self._log.close()
        return code


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    r = Rig(tmp_path_factory.mktemp("voice-rig"))
    try:
        r.start(posture="sit")
        yield r
    finally:
        r.close()


def test_spoken_commands_drive_the_simulated_exoskeleton_over_vcan(
        rig: Rig, measured: Callable[[str, float, str], None]) -> None:
    voice = VoiceProcess(rig.config_path, rig.socket_path, rig.directory / "voice.log")
    start = len(rig.frames())
    try:
        # hear() of the first file also waits out the voice process's cold start in the VM.
        for i, (name, intent, states) in enumerate(SCRIPT):
            t_fed = time.monotonic()
            heard = voice.hear(DEMO_WAVS / name)
            what = "start + first file" if i == 0 else name
            measured(f"voice process, {what} -> heard (VM)", time.monotonic() - t_fed, "s")
            assert [h["intent"] for h in heard] == [intent], f"{name}: heard {heard}"
            assert heard[0]["sent"], f"{name}: not delivered to the motion process: {heard}"
            def reached(wanted: set[str] = states) -> bool:
                return rig.log_since_start().last_state() in wanted

            wait_for(reached, 120.0,
                     f"{states} after {name!r}", poll_s=0.2,
                     watch=[p for p in (rig.sim, rig.motion) if p is not None])
            if intent == "walk":
                time.sleep(2.5)  # take some steps before saying stop
    finally:
        code = voice.stop()
    assert code == 0, voice.log_path.read_text(errors="replace")[-3000:]
    log = rig.log_since_start()
    accepted = [e.text for e in log.events if e.kind == "accepted"]
    assert [a.split()[0] for a in accepted] == [i for _, i, _ in SCRIPT], accepted
    assert all(" from voice " in a for a in accepted), accepted
    assert "walk" in log.states() and log.last_state() == "sit"
    assert "fault" not in log.event_kinds() and "held" not in log.states()
    assert_setpoints_safe(frames_between(rig, start))
    assert min(rig.sim_angles()[1], rig.sim_angles()[4]) > 60.0, "knees not seated"
