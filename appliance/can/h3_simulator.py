"""A simulated Exo-H3 main controller on a python-can bus.

Models what the host relies on, from the protocol facts:

* the 100 Hz status burst, 50-59 in high-resolution mode (silent until a communication
  mode is commanded, low-resolution 110-150 in mode 1), frame 59 last;
* joint dynamics from ``appliance.motion.plant.PlantModel`` (a stiff position servo with
  velocity and acceleration limits), fed with the setpoint after its own clamp to the
  accepted angles of frames 75/80;
* control types per joint: 1 follows setpoints; 5 holds the angle measured when it was
  entered; 0 lets the joint go limp and sag towards the seated posture at a fixed rate;
  2, 3, 6 and 7 are not modelled and behave as 5 (counted);
* with position control on, no setpoint for ``setpoint_timeout_s`` -> the joint holds the
  angle it has, until setpoints come back;
* fault injection from tests (methods below) or from a small Unix datagram control socket
  (``ControlServer``): drop feedback, freeze a joint, report a joint failure state, low
  battery, and malformed frames of several kinds.

What it does not model: torque, stiffness and open-loop control, the task controller and
its gait, the wearer's weight and interaction forces, sensor noise, bus arbitration and
timing at 1 Mbit/s, or the real controller's behaviour at power-on (it starts holding).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import random
import socket
import struct
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import numpy as np
import numpy.typing as npt

from appliance.can import h3_protocol as p
from appliance.motion.config import MotionConfig, PlantConfig
from appliance.motion.plant import PlantModel

log = logging.getLogger(__name__)

DEFAULT_MIN_ACCEPTED_DEG = (-25, 0, -25, -25, 0, -25)  # the controller's defaults
DEFAULT_MAX_ACCEPTED_DEG = (100, 100, 25, 100, 100, 25)
NOMINAL_BATTERY_V = 19.2
LOW_BATTERY_V = 16.0

MALFORMED_KINDS = ("wrong_dlc", "angle_out_of_range", "velocity_out_of_range", "duplicate",
                   "missing", "unknown_id", "extended_id", "garbage", "bad_status")
_UNMODELLED_TYPES = frozenset({p.ControlType.STIFFNESS, p.ControlType.TORQUE,
                               p.ControlType.OPEN_LOOP, p.ControlType.TASK_CONTROLLER})


@dataclass
class SimStats:
    """What the simulated controller saw and did, for tests and the HIL checks."""

    bursts_sent: int = 0
    frames_received: Counter[int] = field(default_factory=Counter)
    rejections: p.RejectionCounter = field(default_factory=p.RejectionCounter)
    setpoints_received: int = 0
    #: setpoint frames with any value outside the accepted angles (clamped before use)
    setpoints_outside_accepted: int = 0
    #: largest |first target - measured angle| when a joint entered position control
    max_enable_offset_deg: float = 0.0
    #: largest change of a position target between consecutive setpoints
    max_setpoint_step_deg: float = 0.0
    setpoint_timeouts: int = 0
    unmodelled_control_types: int = 0
    malformed_sent: Counter[str] = field(default_factory=Counter)
    #: every host command as (monotonic time, id, payload), newest last
    commands: deque[tuple[float, int, bytes]] = field(default_factory=lambda: deque(
        maxlen=20000))


class H3Simulator:
    """The simulated controller. ``start()`` runs it in a thread; ``tick()`` is one cycle."""

    def __init__(self, bus: can.BusABC, plant_config: PlantConfig,
                 initial_angle_deg: npt.ArrayLike, *, period_s: float = 0.01,
                 setpoint_timeout_s: float = 0.05, limp_sag_deg_s: float = 15.0,
                 sag_posture_deg: npt.ArrayLike = (85.0, 90.0, 5.0, 85.0, 90.0, 5.0),
                 clock: Callable[[], float] = time.monotonic, seed: int = 0) -> None:
        self.bus = bus
        self.period_s = period_s
        self.setpoint_timeout_s = setpoint_timeout_s
        self.limp_sag_deg_s = limp_sag_deg_s
        self._sag_posture = np.asarray(sag_posture_deg, dtype=float).reshape(p.N_JOINTS)
        self._clock = clock
        self._rng = random.Random(seed)
        self._lock = threading.RLock()
        self.plant = PlantModel(plant_config, np.asarray(initial_angle_deg, dtype=float))
        self.control_types = [p.ControlType.STOPPED] * p.N_JOINTS
        self.comm_mode = p.CommunicationMode.STOPPED
        self.min_accepted = np.array(DEFAULT_MIN_ACCEPTED_DEG, dtype=float)
        self.max_accepted = np.array(DEFAULT_MAX_ACCEPTED_DEG, dtype=float)
        self._hold_target = self.plant.angle_deg.copy()
        self._setpoint: np.ndarray | None = None
        self._setpoint_t = -math.inf
        self._timed_out = False
        self.stats = SimStats()
        self._t0 = clock()
        self._last_tick = self._t0
        # faults
        self.battery_v = NOMINAL_BATTERY_V
        self.exo_state = 0
        self._drop_until = -math.inf
        self._malformed: deque[str] = deque()
        self._thread: threading.Thread | None = None
        self._running = threading.Event()

    # -- state for observers ------------------------------------------------------------

    @property
    def angle_deg(self) -> np.ndarray:
        with self._lock:
            return self.plant.angle_deg.copy()

    @property
    def velocity_deg_s(self) -> np.ndarray:
        with self._lock:
            return self.plant.velocity_deg_s.copy()

    def snapshot(self) -> dict[str, Any]:
        """JSON-able state (the control socket's ``status``)."""
        with self._lock:
            return {
                "angle_deg": [round(float(v), 2) for v in self.plant.angle_deg],
                "control_types": [int(t) for t in self.control_types],
                "comm_mode": int(self.comm_mode),
                "min_accepted_deg": [int(v) for v in self.min_accepted],
                "max_accepted_deg": [int(v) for v in self.max_accepted],
                "exo_state": self.exo_state,
                "battery_v": self.battery_v,
                "frozen": [bool(f) for f in self.plant.frozen],
                "dropping_feedback": self._clock() < self._drop_until,
                "bursts_sent": self.stats.bursts_sent,
                "setpoints_received": self.stats.setpoints_received,
                "setpoints_outside_accepted": self.stats.setpoints_outside_accepted,
                "max_enable_offset_deg": round(self.stats.max_enable_offset_deg, 3),
                "max_setpoint_step_deg": self.stats.max_setpoint_step_deg,
                "setpoint_timeouts": self.stats.setpoint_timeouts,
                "rejections": self.stats.rejections.as_dict(),
                "malformed_sent": dict(self.stats.malformed_sent),
            }

    # -- fault injection ----------------------------------------------------------------

    def drop_feedback(self, duration_s: float | None = None) -> None:
        """Stop sending status bursts for ``duration_s`` (None: until restored)."""
        with self._lock:
            self._drop_until = math.inf if duration_s is None else self._clock() + duration_s

    def restore_feedback(self) -> None:
        with self._lock:
            self._drop_until = -math.inf

    def freeze_joint(self, joint: int, frozen: bool = True) -> None:
        """A stuck joint: it stops moving whatever it is commanded."""
        with self._lock:
            self.plant.frozen[joint] = frozen

    def fail_joint(self, joint: int) -> None:
        """Report failure state 21+joint and block that joint, as a driver fault would."""
        with self._lock:
            self.exo_state = p.ExoState.FAILURE_RH + joint
            self.plant.frozen[joint] = True

    def report_state(self, exo_state: int) -> None:
        with self._lock:
            self.exo_state = exo_state

    def set_battery(self, battery_v: float) -> None:
        with self._lock:
            self.battery_v = battery_v

    def send_malformed(self, kind: str, count: int = 1) -> None:
        """Corrupt the next ``count`` bursts in the given way (see MALFORMED_KINDS)."""
        if kind not in MALFORMED_KINDS:
            raise ValueError(f"unknown malformed kind {kind!r}")
        with self._lock:
            self._malformed.extend([kind] * count)

    def clear_faults(self) -> None:
        with self._lock:
            self._drop_until = -math.inf
            self.plant.frozen[:] = False
            self.exo_state = 0
            self.battery_v = NOMINAL_BATTERY_V
            self._malformed.clear()

    # -- host commands ------------------------------------------------------------------

    def handle(self, msg: can.Message) -> None:
        """Apply one received frame (untrusted: bad frames are counted and ignored)."""
        now = self._clock()
        if msg.arbitration_id in p.HOST_COMMAND_IDS and not msg.is_extended_id:
            self.stats.commands.append((now, msg.arbitration_id, bytes(msg.data)))
        decoded = p.decode_host_command(msg)
        with self._lock:
            self.stats.frames_received[msg.arbitration_id] += 1
            if isinstance(decoded, p.Rejection):
                # frames with other ids belong to other devices: ignored, not counted
                if (decoded.kind is not p.RejectKind.UNKNOWN_ID
                        and self.stats.rejections.add(decoded)):
                    log.warning("simulated H3: rejected host frame (%s): %s",
                                    decoded.kind.value, decoded.detail)
                return
            if isinstance(decoded, p.ControlTypeCommand):
                self._apply_control_types(decoded.types, now)
            elif isinstance(decoded, p.PositionSetpointCommand):
                self._apply_setpoint(np.array(decoded.setpoint_deg, dtype=float), now)
            elif isinstance(decoded, p.AcceptedAnglesCommand):
                self._apply_accepted(decoded)
            else:
                self.comm_mode = decoded.mode

    def _apply_control_types(self, types: tuple[p.ControlType, ...], now: float) -> None:
        angle = self.plant.angle_deg
        if (any(t == p.ControlType.POSITION for t in types) and self._setpoint is not None
                and now - self._setpoint_t > self.setpoint_timeout_s):
            self._timed_out = True  # a stale setpoint is never a target: hold until a new one
        for j, new in enumerate(types):
            old = self.control_types[j]
            if new in _UNMODELLED_TYPES:
                self.stats.unmodelled_control_types += 1
            if new == old:
                continue
            if new == p.ControlType.POSITION:
                target = self._position_target(j)
                self.stats.max_enable_offset_deg = max(self.stats.max_enable_offset_deg,
                                                       abs(target - angle[j]))
            self._hold_target[j] = angle[j]
            self.control_types[j] = new

    def _position_target(self, j: int) -> float:
        if self._setpoint is None or self._timed_out:
            return float(self.plant.angle_deg[j])
        return float(np.clip(self._setpoint[j], self.min_accepted[j], self.max_accepted[j]))

    def _apply_setpoint(self, sp: np.ndarray, now: float) -> None:
        self.stats.setpoints_received += 1
        if np.any(sp < self.min_accepted) or np.any(sp > self.max_accepted):
            self.stats.setpoints_outside_accepted += 1
        clamped = np.clip(sp, self.min_accepted, self.max_accepted)
        position = np.array([t == p.ControlType.POSITION for t in self.control_types])
        if self._setpoint is not None and not self._timed_out and np.any(position):
            prev = np.clip(self._setpoint, self.min_accepted, self.max_accepted)
            step = float(np.max(np.abs(clamped - prev)[position]))
            self.stats.max_setpoint_step_deg = max(self.stats.max_setpoint_step_deg, step)
        self._setpoint = sp
        self._setpoint_t = now
        self._timed_out = False

    def _apply_accepted(self, cmd: p.AcceptedAnglesCommand) -> None:
        new = np.array(cmd.angles_deg, dtype=float)
        lo = self.min_accepted if cmd.is_max else new
        hi = new if cmd.is_max else self.max_accepted
        if np.any(lo > hi):
            # 75 and 80 arrive one at a time, so a transient min > max is stored as sent;
            # the clamp then pins such a joint at the max until the pair is consistent.
            log.info("simulated H3: accepted min > max on some joint (until the pair agrees)")
        if cmd.is_max:
            self.max_accepted = new
        else:
            self.min_accepted = new

    # -- one cycle ----------------------------------------------------------------------

    def tick(self, dt_s: float | None = None) -> None:
        """Advance the joints one cycle and send the status burst for the new state."""
        now = self._clock()
        with self._lock:
            dt = self.period_s if dt_s is None else dt_s
            self._step_joints(now, dt)
            frames = self._burst(now)
        for m in frames:
            try:
                self.bus.send(m, timeout=0.005)
            except (can.CanError, OSError) as exc:
                log.debug("simulated H3: send failed: %s", exc)
                break

    def _step_joints(self, now: float, dt: float) -> None:
        angle = self.plant.angle_deg
        following = any(t == p.ControlType.POSITION for t in self.control_types)
        if (following and self._setpoint is not None and not self._timed_out
                and now - self._setpoint_t > self.setpoint_timeout_s):
            self._timed_out = True
            self.stats.setpoint_timeouts += 1
            self._hold_target = angle.copy()
            log.info("simulated H3: setpoints stopped for > %.0f ms: holding",
                     self.setpoint_timeout_s * 1e3)
        target = self._hold_target.copy()
        limp = np.zeros(p.N_JOINTS, dtype=bool)
        for j, t in enumerate(self.control_types):
            if t == p.ControlType.POSITION and self._setpoint is not None and not (
                    self._timed_out):
                target[j] = np.clip(self._setpoint[j], self.min_accepted[j],
                                    self.max_accepted[j])
            elif t == p.ControlType.DISABLED:
                limp[j] = True
                target[j] = angle[j]
        self.plant.step(target, dt)
        if np.any(limp):
            q = self.plant.angle_deg.copy()
            v = self.plant.velocity_deg_s.copy()
            delta = np.clip(self._sag_posture - angle, -self.limp_sag_deg_s * dt,
                            self.limp_sag_deg_s * dt)
            delta[self.plant.frozen] = 0.0
            q[limp] = angle[limp] + delta[limp]
            v[limp] = delta[limp] / dt
            self.plant.angle_deg, self.plant.velocity_deg_s = q, v
        # the mechanical stops
        self.plant.angle_deg = np.clip(self.plant.angle_deg, p.PHYSICAL_MIN_ANGLE_DEG,
                                       p.PHYSICAL_MAX_ANGLE_DEG)

    def _burst(self, now: float) -> list[can.Message]:
        if now < self._drop_until or self.comm_mode in (p.CommunicationMode.STOPPED,
                                                        p.CommunicationMode.CAPTURE):
            return []
        q, v = self.plant.angle_deg, self.plant.velocity_deg_s
        torque = 0.2 * (self._hold_target - q)  # a token value; torque is not modelled
        run_time = max(0.0, now - self._t0)
        if self.comm_mode == p.CommunicationMode.LOW_RESOLUTION:
            return self._low_res(q, torque, run_time)
        frames = [
            p.encode_leg_triplet(50, *q[:3]), p.encode_leg_triplet(51, *q[3:]),
            p.encode_leg_triplet(52, *np.clip(v[:3], -999, 999)),
            p.encode_leg_triplet(53, *np.clip(v[3:], -999, 999)),
            p.encode_leg_triplet(54, *torque[:3]), p.encode_leg_triplet(55, *torque[3:]),
            p.encode_leg_triplet(56, *torque[:3]), p.encode_leg_triplet(57, *torque[3:]),
            p.encode_foot_switches(self._foot_switches(q), min(25.5, max(0.0, self.battery_v))),
            p.encode_status(self.exo_state, run_time),
        ]
        msgs = [can.Message(arbitration_id=f.arbitration_id, data=f.data,
                            is_extended_id=False) for f in frames]
        if self._malformed:
            kind = self._malformed.popleft()
            msgs = self._corrupt(msgs, kind)
            self.stats.malformed_sent[kind] += 1
        self.stats.bursts_sent += 1
        return msgs

    @staticmethod
    def _foot_switches(q: np.ndarray) -> tuple[int, int, int, int]:
        # Heel and toe down when the leg is near standing (hip and knee nearly straight).
        right = int(abs(q[0]) < 20 and abs(q[1]) < 20)
        left = int(abs(q[3]) < 20 and abs(q[4]) < 20)
        return (right, right, left, left)

    def _low_res(self, q: np.ndarray, torque: np.ndarray, run_time: float
                 ) -> list[can.Message]:
        def int8s(values: np.ndarray) -> bytes:
            return struct.pack("<6b", *(int(np.clip(round(x), -128, 127)) for x in values))

        foot = self._foot_switches(q)
        payloads = {
            110: int8s(q), 120: int8s(torque),
            130: bytes([*foot, min(255, round(self.battery_v * 10)), 0]),
            140: int8s(torque), 150: bytes([self.exo_state, 0, 0, 0, 0, 0]),
        }
        self.stats.bursts_sent += 1
        return [can.Message(arbitration_id=i, data=d, is_extended_id=False)
                for i, d in payloads.items()]

    def _corrupt(self, msgs: list[can.Message], kind: str) -> list[can.Message]:
        rng = self._rng
        if kind == "wrong_dlc":
            i = rng.randrange(10)
            msgs[i] = can.Message(arbitration_id=msgs[i].arbitration_id,
                                  data=bytes(msgs[i].data)[:rng.choice([0, 3, 5])],
                                  is_extended_id=False)
        elif kind == "angle_out_of_range":
            msgs[0] = can.Message(arbitration_id=50, data=struct.pack("<3h", 1500, 0, 0),
                                  is_extended_id=False)
        elif kind == "velocity_out_of_range":
            msgs[2] = can.Message(arbitration_id=52, data=struct.pack("<3h", 0, 30000, 0),
                                  is_extended_id=False)
        elif kind == "duplicate":
            msgs.insert(5, msgs[1])
        elif kind == "missing":
            del msgs[rng.randrange(9)]
        elif kind == "unknown_id":
            msgs.insert(3, can.Message(arbitration_id=60, data=bytes(6), is_extended_id=False))
        elif kind == "extended_id":
            msgs.insert(3, can.Message(arbitration_id=50, data=bytes(6), is_extended_id=True))
        elif kind == "garbage":
            i = rng.randrange(9)
            msgs[i] = can.Message(arbitration_id=msgs[i].arbitration_id,
                                  data=rng.randbytes(rng.randint(0, 8)), is_extended_id=False)
        elif kind == "bad_status":
            msgs[9] = can.Message(arbitration_id=59, data=bytes([0, 0, 0, 0, 99, 0]),
                                  is_extended_id=False)
        return msgs

    # -- threaded run -------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        """Cycle every ``period_s`` until ``stop`` is set, receiving commands in between."""
        next_t = self._clock() + self.period_s
        last = self._clock()
        while not stop.is_set():
            while True:
                remaining = next_t - self._clock()
                if remaining <= 0:
                    break
                try:
                    msg = self.bus.recv(timeout=remaining)
                except (can.CanError, OSError) as exc:
                    log.debug("simulated H3: receive failed: %s", exc)
                    time.sleep(max(0.0, remaining))
                    continue
                if msg is not None:
                    self.handle(msg)
            now = self._clock()
            self.tick(min(3 * self.period_s, max(1e-4, now - last)))
            last = now
            next_t += self.period_s
            if next_t < now - self.period_s:  # far behind (suspended): resynchronise
                next_t = now + self.period_s

    def start(self) -> None:
        """Run in a daemon thread (in-process use: demo and unit tests)."""
        if self._thread is not None:
            return
        self._running.clear()
        self._thread = threading.Thread(target=self.run, args=(self._running,),
                                        name="h3-simulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._running.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None


# --- control socket -----------------------------------------------------------------------

MAX_CONTROL_BYTES = 1024


def _joint_index(value: object) -> int:
    if isinstance(value, str) and value in p.JOINT_NAMES:
        return p.JOINT_NAMES.index(value)
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < p.N_JOINTS:
        return value
    raise ValueError(f"joint must be one of {', '.join(p.JOINT_NAMES)}")


def _number(msg: dict[str, Any], key: str, lo: float, hi: float,
            default: float | None = None) -> float:
    value = msg.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            lo <= float(value) <= hi):
        raise ValueError(f"{key} must be a number in [{lo:g}, {hi:g}]")
    return float(value)


def apply_control_message(sim: H3Simulator, raw: bytes) -> dict[str, Any]:
    """Apply one control-socket datagram (JSON object with a ``fault`` key); never raises.

    Returns the reply: ``{"ok": true, ...}`` or ``{"ok": false, "error": ...}``.
    """
    try:
        if len(raw) > MAX_CONTROL_BYTES:
            raise ValueError("message too long")
        msg = json.loads(raw.decode("utf-8"))
        if not isinstance(msg, dict) or not isinstance(msg.get("fault"), str):
            raise ValueError('expected a JSON object with a "fault" string')
        fault = msg["fault"]
        if fault == "drop_feedback":
            duration = msg.get("duration_s")
            sim.drop_feedback(None if duration is None else _number(msg, "duration_s", 0, 3600))
        elif fault == "restore_feedback":
            sim.restore_feedback()
        elif fault in ("freeze_joint", "unfreeze_joint"):
            sim.freeze_joint(_joint_index(msg.get("joint")), fault == "freeze_joint")
        elif fault == "joint_failure":
            sim.fail_joint(_joint_index(msg.get("joint")))
        elif fault == "exo_state":
            sim.report_state(int(_number(msg, "exo_state", 0, 255)))
        elif fault == "battery":
            sim.set_battery(_number(msg, "battery_v", 0.0, 25.5, LOW_BATTERY_V))
        elif fault == "malformed":
            kind = msg.get("kind")
            if kind not in MALFORMED_KINDS:
                raise ValueError(f"kind must be one of {', '.join(MALFORMED_KINDS)}")
            sim.send_malformed(kind, int(_number(msg, "count", 1, 100000, 1)))
        elif fault == "clear":
            sim.clear_faults()
        elif fault != "status":
            raise ValueError(f"unknown fault {fault!r}")
        return {"ok": True, "status": sim.snapshot()}
    except (ValueError, UnicodeDecodeError) as exc:
        return {"ok": False, "error": str(exc)}


class ControlServer:
    """Unix datagram socket for fault injection into an out-of-process simulator.

    The socket is created mode 0600 (only the test user may inject faults); replies go back
    to the sender's address when it has one.
    """

    def __init__(self, sim: H3Simulator, path: str | Path) -> None:
        self.sim = sim
        self.path = Path(path)
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        old = os.umask(0o177)
        try:
            self._sock.bind(str(self.path))
        finally:
            os.umask(old)
        self._sock.settimeout(0.2)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def serve(self) -> None:
        while not self._stop.is_set():
            try:
                raw, addr = self._sock.recvfrom(MAX_CONTROL_BYTES + 1)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                raise
            reply = apply_control_message(self.sim, raw)
            if not reply["ok"]:
                log.warning("simulated H3 control: %s", reply["error"])
            if addr:
                with contextlib.suppress(OSError):
                    self._sock.sendto(json.dumps(reply).encode(), addr)

    def start(self) -> None:
        self._thread = threading.Thread(target=self.serve, name="h3-sim-control",
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self._sock.close()
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


def send_control(path: str | Path, message: dict[str, Any], timeout_s: float = 2.0
                 ) -> dict[str, Any]:
    """Send one control message to a running simulator and return its reply."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="h3sim-") as tmp:
        reply_path = os.path.join(tmp, "reply.sock")
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
            sock.bind(reply_path)
            sock.settimeout(timeout_s)
            sock.sendto(json.dumps(message).encode(), str(path))
            data = sock.recv(65536)
    reply = json.loads(data)
    if not isinstance(reply, dict):
        raise ValueError("bad reply from simulator")
    return reply


def posture_angles_deg(posture: str, motion: MotionConfig) -> np.ndarray:
    """Joint angles of the named start posture, from the motion configuration's profile."""
    if posture == "stand":
        return np.zeros(p.N_JOINTS)
    if posture != "sit":
        raise ValueError("posture must be sit or stand")
    from appliance.motion.trajectories import SitStandTrajectory

    sit = SitStandTrajectory(motion.profile, motion.sit_stand_duration_s).sit_posture_deg
    return np.asarray(sit, dtype=float)


def simulator_from_config(bus: can.BusABC, posture: str,
                          config_path: str | Path | None = None, **kwargs: Any
                          ) -> H3Simulator:
    """A simulator with the plant, period and sag posture of the appliance configuration."""
    from appliance.can.config import load_can_config
    from appliance.motion.config import load_motion_config

    motion = load_motion_config(config_path, check=False)
    can_cfg = load_can_config(config_path)
    options: dict[str, Any] = {
        "period_s": motion.control_period_s,
        "setpoint_timeout_s": can_cfg.sim_setpoint_timeout_s,
        "limp_sag_deg_s": can_cfg.sim_limp_sag_deg_s,
        "sag_posture_deg": posture_angles_deg("sit", motion),
    }
    options.update(kwargs)
    return H3Simulator(bus, motion.plant, posture_angles_deg(posture, motion), **options)
