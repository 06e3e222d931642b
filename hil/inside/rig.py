"""A HIL rig: private vcan, ``candump``, ``exovoice sim-exo`` and ``exovoice motion`` on it.

The motion process runs with a copy of the shipped configuration (``appconfig``) so the
limits, timeouts and profile under test are the ones the appliance ships with. Intents go
over the real intent socket, from the project's own sender (what ``exovoice send`` and the
voice process use); the voice heartbeat comes from a separate process that a test can kill.
"""

from __future__ import annotations

import signal
from dataclasses import dataclass, field
from pathlib import Path

from hil.inside import simctl, vcan
from hil.inside.appconfig import write_vm_config
from hil.inside.processes import START_TIMEOUT_S, ExovoiceProcess, wait_for
from hil.inside.runlog import RunLog, RunLogFollower
from hil.inside.wire import Candump, WireFrame

#: A stand-in for the voice process's heartbeat: the same sender class, source "voice".
HEARTBEAT_SCRIPT = """
import sys, time
from pathlib import Path
from appliance.runtime.intent_socket import IntentSender
sender = IntentSender(Path(sys.argv[1]), source="voice")
period = float(sys.argv[2])
print("heartbeat sender running", flush=True)
while True:
    try:
        sender.send_control("heartbeat")
    except OSError as exc:
        print("heartbeat not delivered:", exc, flush=True)
    time.sleep(period)
"""


@dataclass
class Rig:
    directory: Path
    channel: str = ""
    config_path: Path = field(default_factory=Path)
    sim: ExovoiceProcess | None = None
    motion: ExovoiceProcess | None = None
    heartbeat: ExovoiceProcess | None = None
    dump: Candump | None = None
    motion_starts: int = 0
    _config: dict[str, str | bool | int | float] = field(default_factory=dict)
    _follower: RunLogFollower | None = None

    @property
    def control(self) -> Path:
        return self.directory / "sim.sock"

    @property
    def socket_path(self) -> Path:
        return self.directory / "intent.sock"

    @property
    def run_log_path(self) -> Path:
        """The current motion process's run log (each start gets its own file)."""
        return self.directory / f"run-{self.motion_starts}.log"

    # -- bring-up ------------------------------------------------------------------------
    def start(self, posture: str = "sit", **config: str | bool | int | float) -> Rig:
        self.start_simulator(posture, **config)
        self.start_motion()
        return self

    def start_simulator(self, posture: str = "sit", **config: str | bool | int | float) -> Rig:
        """A private vcan, ``candump`` on it and ``exovoice sim-exo``; no motion process yet."""
        vcan.load_module()
        self.channel = vcan.unused_name()
        vcan.create(self.channel)
        self._config = config
        self.config_path = write_vm_config(self.directory, self.channel, **config)
        self.dump = Candump(self.channel, self.directory / "candump.log")
        self.sim = ExovoiceProcess(
            "sim-exo", ["sim-exo", "--channel", self.channel, "--posture", posture,
                        "--config", str(self.config_path), "--control", str(self.control)],
            self.directory / "sim.log")  # fmt: skip
        wait_for(lambda: simctl.answers(self.control), START_TIMEOUT_S, "sim-exo", watch=[self.sim])
        return self

    def start_motion(self) -> None:
        """Start ``exovoice motion`` and wait until it runs its loop (socket up, ticks logged)."""
        self.motion_starts += 1
        self.config_path = write_vm_config(self.directory, self.channel, **{
            "runtime__run_log_path": str(self.run_log_path), **self._config})
        self.motion = ExovoiceProcess(
            "motion", ["motion", "--config", str(self.config_path), "--channel", self.channel,
                       "--interface", "socketcan"],
            self.directory / f"motion-{self.motion_starts}.log")  # fmt: skip
        procs = [p for p in (self.sim, self.motion) if p is not None]
        wait_for(lambda: self.socket_path.exists() and self.log_since_start().ticks,
                 START_TIMEOUT_S, "the motion loop's first ticks", poll_s=0.2, watch=procs)

    def start_heartbeat(self, period_s: float = 0.25) -> None:
        self.stop_heartbeat()
        self.heartbeat = ExovoiceProcess.python(
            "voice heartbeat", ["-c", HEARTBEAT_SCRIPT, str(self.socket_path), str(period_s)],
            self.directory / "heartbeat.log")  # fmt: skip
        wait_for(lambda: "running" in self.heartbeat.log_text() if self.heartbeat else False,
                 START_TIMEOUT_S, "the heartbeat sender", watch=[self.heartbeat])

    def stop_heartbeat(self, sig: int = signal.SIGTERM) -> None:
        if self.heartbeat is not None:
            if sig == signal.SIGKILL:
                self.heartbeat.kill()
            self.heartbeat.stop()
            self.heartbeat = None

    def close(self) -> None:
        self.stop_heartbeat()
        for proc in (self.motion, self.sim):
            if proc is not None:
                proc.stop()
        if self.dump is not None:
            self.dump.stop()
        if self.channel:
            vcan.delete(self.channel)

    # -- driving -------------------------------------------------------------------------
    def send(self, kind: str, source: str = "caregiver") -> None:
        """An intent (or ``reset``) over the real socket, as ``exovoice send`` does."""
        from appliance.runtime.intent_socket import IntentSender

        with IntentSender(self.socket_path, source=source) as sender:
            if kind == "reset":
                sender.send_control("reset")
            else:
                sender.send_intent(kind, confidence=1.0)

    # -- observing -----------------------------------------------------------------------
    def log_since_start(self) -> RunLog:
        """The run log of the current motion process (read incrementally)."""
        if self._follower is None or self._follower.path != self.run_log_path:
            self._follower = RunLogFollower(self.run_log_path)
        return self._follower.read()

    def wait_state(self, state: str, timeout_s: float = 60.0) -> RunLog:
        procs = [p for p in (self.sim, self.motion) if p is not None]
        return wait_for(lambda: (lg := self.log_since_start()) and lg.last_state() == state
                        and lg, timeout_s, f"motion state {state!r}", poll_s=0.2, watch=procs)

    def wait_state_in(self, states: set[str], timeout_s: float = 60.0) -> RunLog:
        procs = [p for p in (self.sim, self.motion) if p is not None]
        return wait_for(lambda: (lg := self.log_since_start()) and lg.last_state() in states
                        and lg, timeout_s, f"motion state in {sorted(states)}", poll_s=0.2,
                        watch=procs)  # fmt: skip

    def frames(self) -> list[WireFrame]:
        assert self.dump is not None
        return self.dump.frames()

    def sim_status(self) -> dict[str, object]:
        return simctl.status(self.control)

    def sim_angles(self) -> list[float]:
        """The simulated joints' angles (what the wearer's legs do), wire order."""
        return [float(a) for a in simctl.status(self.control)["angle_deg"]]

    def describe(self) -> str:
        parts = [p.describe() for p in (self.sim, self.motion, self.heartbeat) if p]
        return "\n".join(parts)

