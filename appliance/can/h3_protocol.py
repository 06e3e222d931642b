"""The Exo-H3 CAN wire protocol: pure encode and decode, no I/O.

Written from the protocol facts in ``shared/reference/exo-h3-can.md`` (classic CAN, 11-bit
IDs, 1 Mbit/s). Everything the exoskeleton sends is untrusted: a decoder never raises and
never produces a partial value; it returns either a decoded frame or a typed ``Rejection``
whose ``kind`` is counted by ``RejectionCounter``. Everything the host sends is encoded here
as the last step before the wire, so encoders refuse (``EncodeError``) instead of saturating:
a value that does not fit the frame is a bug upstream and must never be widened or wrapped
into something the exoskeleton would execute.

Units: angles in degrees, velocities in deg/s, torques in N·m, voltage in volts, H3 joint
convention (flexion positive, standing = 0). Joint order on the wire is always
RH RK RA LH LK LA.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Final, Protocol

import numpy as np
import numpy.typing as npt

# --- identifiers -------------------------------------------------------------------------

JOINT_NAMES: Final = ("rh", "rk", "ra", "lh", "lk", "la")
N_JOINTS: Final = 6

# Host -> exoskeleton.
ID_CONTROL_TYPE: Final = 71
ID_POSITION_SETPOINT: Final = 72
ID_MIN_ANGLES_ACCEPTED: Final = 75
ID_MAX_ANGLES_ACCEPTED: Final = 80
ID_COMMUNICATION_MODE: Final = 85
HOST_COMMAND_IDS: Final = frozenset(
    {ID_CONTROL_TYPE, ID_POSITION_SETPOINT, ID_MIN_ANGLES_ACCEPTED, ID_MAX_ANGLES_ACCEPTED,
     ID_COMMUNICATION_MODE}
)

# Exoskeleton -> host, high-resolution mode.
ID_RIGHT_ANGLE: Final = 50
ID_LEFT_ANGLE: Final = 51
ID_RIGHT_VELOCITY: Final = 52
ID_LEFT_VELOCITY: Final = 53
ID_RIGHT_TORQUE: Final = 54
ID_LEFT_TORQUE: Final = 55
ID_RIGHT_MOTOR_TORQUE: Final = 56
ID_LEFT_MOTOR_TORQUE: Final = 57
ID_FOOT_SWITCHES: Final = 58
ID_STATUS: Final = 59  # last frame of every burst: the host's cycle clock
FEEDBACK_IDS: Final = tuple(range(50, 60))

# Exoskeleton -> host, low-resolution mode (the host does not read these; the simulator
# emits them so a host that forgets to select high resolution sees what the real one sends).
LOW_RES_IDS: Final = (110, 120, 130, 140, 150)

COMMAND_DLC: Final = 6  # every host command used here is 6 bytes, one per joint
FEEDBACK_DLC: Final = 6  # every high-resolution frame is 6 bytes

INT8_MIN: Final = -128
INT8_MAX: Final = 127


class ControlType(enum.IntEnum):
    """Per-joint control type (frame 71)."""

    DISABLED = 0  # no motor voltage: the joint goes limp. Only for an explicit shutdown.
    POSITION = 1
    STIFFNESS = 2
    TORQUE = 3
    STOPPED = 5  # "motor stopped": holds the measured angle. The protective stop.
    OPEN_LOOP = 6
    TASK_CONTROLLER = 7  # all six joints must be 7 together


class CommunicationMode(enum.IntEnum):
    """Frame 85, byte 0."""

    STOPPED = 0
    LOW_RESOLUTION = 1
    CAPTURE = 2
    HIGH_RESOLUTION = 3


class ExoState(enum.IntEnum):
    """Task-controller state codes of frame 59 byte 0 that the reference names.

    Other codes exist on the device; they are carried through as plain ints.
    """

    STOPPING = 13
    STANDING_UP = 14
    SITTING_DOWN = 15
    SEATED = 16
    ALL_JOINTS_BLOCKED = 19
    FAILURE_RH = 21
    FAILURE_RK = 22
    FAILURE_RA = 23
    FAILURE_LH = 24
    FAILURE_LK = 25
    FAILURE_LA = 26


def failed_joint(exo_state: int) -> int | None:
    """Index (0..5, wire order) of the joint a failure state names, else None."""
    if ExoState.FAILURE_RH <= exo_state <= ExoState.FAILURE_LA:
        return exo_state - ExoState.FAILURE_RH
    return None


# --- physical plausibility of feedback -------------------------------------------------

# Range of motion of the device (reference: hip 105 flex / 30 ext, knee 105 / 5, ankle 30 / 30),
# in wire order. The joints have mechanical stops, so a reading beyond them (plus a small
# tolerance for sensor offset) is a broken frame or a broken sensor, never a real posture.
PHYSICAL_MIN_ANGLE_DEG: Final = (-30.0, -5.0, -30.0, -30.0, -5.0, -30.0)
PHYSICAL_MAX_ANGLE_DEG: Final = (105.0, 105.0, 30.0, 105.0, 105.0, 30.0)
ANGLE_TOLERANCE_DEG: Final = 2.0
# No human joint driven by this device moves near this fast; the int16 field allows 3276.7.
MAX_PLAUSIBLE_VELOCITY_DEG_S: Final = 1000.0
# Peak actuator torque is 152 N·m; beyond 250 N·m the value is not a measurement.
MAX_PLAUSIBLE_TORQUE_NM: Final = 250.0


# --- errors and rejections -------------------------------------------------------------


class EncodeError(ValueError):
    """A host command value cannot be put on the wire as given (never saturated)."""


class RejectKind(enum.Enum):
    """Why an incoming frame or burst was not used. Counted per kind, logged once per kind."""

    NOT_CLASSIC_DATA_FRAME = "not_classic_data_frame"  # extended id, remote, error or FD
    UNKNOWN_ID = "unknown_id"
    WRONG_DLC = "wrong_dlc"
    BAD_VALUE = "bad_value"  # a field outside its enumeration or encoding range
    ANGLE_OUT_OF_RANGE = "angle_out_of_range"
    VELOCITY_OUT_OF_RANGE = "velocity_out_of_range"
    TORQUE_OUT_OF_RANGE = "torque_out_of_range"
    RUN_TIME_OUT_OF_RANGE = "run_time_out_of_range"
    BURST_DUPLICATE = "burst_duplicate"  # an ID twice in one burst: cycles mixed up
    BURST_INCOMPLETE = "burst_incomplete"  # frame 59 arrived before all of 50-58
    BURST_TAINTED = "burst_tainted"  # a frame of the burst was rejected


@dataclass(frozen=True, slots=True)
class Rejection:
    kind: RejectKind
    arbitration_id: int
    detail: str


class CanFrameLike(Protocol):
    """The attributes of ``can.Message`` the decoder reads (kept structural: no I/O here)."""

    arbitration_id: int
    data: bytearray
    dlc: int
    is_extended_id: bool
    is_remote_frame: bool
    is_error_frame: bool
    is_fd: bool


@dataclass(frozen=True, slots=True)
class Frame:
    """An encoded host command: what the driver turns into a ``can.Message``."""

    arbitration_id: int
    data: bytes


# --- encoding (host -> exoskeleton) ----------------------------------------------------


def _six(values: Sequence[float] | npt.ArrayLike, what: str) -> list[float]:
    try:
        if isinstance(values, list | tuple):  # the per-tick path: skip numpy's overhead
            seq = [float(v) for v in values]
        else:
            seq = [float(v) for v in np.asarray(values, dtype=float).reshape(-1)]
    except (TypeError, ValueError) as exc:
        raise EncodeError(f"{what}: not numeric ({exc})") from None
    if len(seq) != N_JOINTS:
        raise EncodeError(f"{what}: need {N_JOINTS} values, got {len(seq)}")
    return seq


def round_half_away_from_zero(value_deg: float) -> int:
    """Rounding used for whole-degree setpoints: symmetric for flexion and extension."""
    return int(math.copysign(math.floor(abs(value_deg) + 0.5), value_deg))


def setpoint_bytes(q_cmd_deg: Sequence[float] | npt.ArrayLike) -> list[int]:
    """Whole-degree int8 values for frame 72, or EncodeError.

    Refuses non-finite values and values whose rounding leaves int8. Never clamps: the
    argument is the already-limited command and is encoded as it is or not at all.
    """
    out = []
    for i, v in enumerate(_six(q_cmd_deg, "position setpoint")):
        if not math.isfinite(v):
            raise EncodeError(f"position setpoint {JOINT_NAMES[i]}: not finite ({v})")
        r = round_half_away_from_zero(v)
        if not INT8_MIN <= r <= INT8_MAX:
            raise EncodeError(f"position setpoint {JOINT_NAMES[i]}: {v:g} deg outside int8")
        out.append(r)
    return out


def encode_position_setpoint(q_cmd_deg: Sequence[float] | npt.ArrayLike) -> Frame:
    """Frame 72: one signed byte per joint, whole degrees, rounded half away from zero."""
    return Frame(ID_POSITION_SETPOINT, struct.pack("<6b", *setpoint_bytes(q_cmd_deg)))


def encode_control_type(types: ControlType | Sequence[ControlType | int]) -> Frame:
    """Frame 71. A single value is applied to all six joints."""
    seq = [types] * N_JOINTS if isinstance(types, int) else list(types)
    if len(seq) != N_JOINTS:
        raise EncodeError(f"control type: need {N_JOINTS} values, got {len(seq)}")
    codes = []
    for i, t in enumerate(seq):
        if isinstance(t, bool) or not isinstance(t, int):
            raise EncodeError(f"control type {JOINT_NAMES[i]}: not an integer code ({t!r})")
        try:
            codes.append(int(ControlType(t)))
        except ValueError:
            raise EncodeError(f"control type {JOINT_NAMES[i]}: unknown code {t}") from None
    has_task = [c == ControlType.TASK_CONTROLLER for c in codes]
    if any(has_task) and not all(has_task):
        raise EncodeError("control type 7 (task controller) must be set on all six joints")
    return Frame(ID_CONTROL_TYPE, bytes(codes))


def _accepted_angle_bytes(angles_deg: Sequence[int] | npt.ArrayLike, what: str) -> list[int]:
    out = []
    for i, v in enumerate(_six(angles_deg, what)):
        if not math.isfinite(v) or v != math.floor(v):
            raise EncodeError(f"{what} {JOINT_NAMES[i]}: must be a whole number of degrees")
        if not INT8_MIN <= v <= INT8_MAX:
            raise EncodeError(f"{what} {JOINT_NAMES[i]}: {v:g} outside int8")
        out.append(int(v))
    return out


def encode_min_angles_accepted(min_deg: Sequence[int] | npt.ArrayLike) -> Frame:
    """Frame 75: the controller's own lower clamp, whole degrees per joint."""
    values = _accepted_angle_bytes(min_deg, "min accepted angle")
    return Frame(ID_MIN_ANGLES_ACCEPTED, struct.pack("<6b", *values))


def encode_max_angles_accepted(max_deg: Sequence[int] | npt.ArrayLike) -> Frame:
    """Frame 80: the controller's own upper clamp, whole degrees per joint."""
    values = _accepted_angle_bytes(max_deg, "max accepted angle")
    return Frame(ID_MAX_ANGLES_ACCEPTED, struct.pack("<6b", *values))


def encode_communication_mode(mode: CommunicationMode | int) -> Frame:
    """Frame 85: mode in byte 0, the other five bytes zero (host frames are DLC 6)."""
    if isinstance(mode, bool) or not isinstance(mode, int):
        raise EncodeError(f"communication mode: not an integer ({mode!r})")
    try:
        m = CommunicationMode(mode)
    except ValueError:
        raise EncodeError(f"communication mode: unknown code {mode}") from None
    return Frame(ID_COMMUNICATION_MODE, bytes([int(m), 0, 0, 0, 0, 0]))


# --- feedback encoding (simulator side) ------------------------------------------------


def _int16x10(values: Iterable[float], what: str) -> bytes:
    raw = []
    for v in values:
        if not math.isfinite(v):
            raise EncodeError(f"{what}: not finite")
        r = round_half_away_from_zero(v * 10.0)
        if not -32768 <= r <= 32767:
            raise EncodeError(f"{what}: {v:g} outside int16/10")
        raw.append(r)
    return struct.pack("<3h", *raw)


def encode_leg_triplet(arbitration_id: int, hip: float, knee: float, ankle: float) -> Frame:
    """Frames 50-57: three int16 LE (hip, knee, ankle) in tenths of the unit."""
    if arbitration_id not in range(50, 58):
        raise EncodeError(f"leg triplet frames are 50-57, not {arbitration_id}")
    return Frame(arbitration_id, _int16x10((hip, knee, ankle), f"frame {arbitration_id}"))


def encode_foot_switches(
    switches: Sequence[int], battery_v: float, trigger_input: int = 0
) -> Frame:
    """Frame 58: RH heel, R toe, L heel, L toe, battery volts x10, trigger input."""
    if len(switches) != 4 or any(not 0 <= int(s) <= 255 for s in switches):
        raise EncodeError("foot switches: need four bytes")
    if not math.isfinite(battery_v) or not 0 <= round(battery_v * 10) <= 255:
        raise EncodeError(f"battery voltage {battery_v} outside 0-25.5 V")
    if not 0 <= trigger_input <= 255:
        raise EncodeError("trigger input: not a byte")
    return Frame(
        ID_FOOT_SWITCHES,
        bytes([*(int(s) for s in switches), round(battery_v * 10), trigger_input]),
    )


def encode_status(
    exo_state: int, run_time_s: float, app_command: int = 0, trigger_counter: int = 0
) -> Frame:
    """Frame 59: state, app command, trigger counter, run time as minutes/seconds/centis.

    Run time wraps at 256 minutes (the minutes field is one byte).
    """
    for name, v in (("exo state", exo_state), ("app command", app_command),
                    ("trigger counter", trigger_counter)):
        if not 0 <= v <= 255:
            raise EncodeError(f"{name}: not a byte ({v})")
    if not math.isfinite(run_time_s) or run_time_s < 0:
        raise EncodeError("run time must be finite and >= 0")
    total_cs = int(run_time_s * 100) % (256 * 60 * 100)
    minutes, rest = divmod(total_cs, 6000)
    seconds, centis = divmod(rest, 100)
    return Frame(ID_STATUS, bytes([exo_state, app_command, trigger_counter, minutes, seconds,
                                   centis]))


# --- decoding --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class LegTriplet:
    """Decoded frame 50-57: hip, knee, ankle of one leg, in the frame's unit."""

    arbitration_id: int
    values: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class FootSwitches:
    """Decoded frame 58. Switch bytes are kept raw: the reference does not say 0/1 only."""

    switches: tuple[int, int, int, int]  # right heel, right toe, left heel, left toe
    battery_v: float
    trigger_input: int


@dataclass(frozen=True, slots=True)
class Status:
    """Decoded frame 59."""

    exo_state: int
    app_command: int
    trigger_counter: int
    run_time_s: float


FeedbackFrame = LegTriplet | FootSwitches | Status


def _frame_shape_rejection(msg: CanFrameLike, allowed_ids: frozenset[int] | range
                           | tuple[int, ...]) -> Rejection | None:
    """Common checks: classic data frame, known id, DLC 6 matching the payload."""
    arb = int(getattr(msg, "arbitration_id", -1))
    if (getattr(msg, "is_extended_id", False) or getattr(msg, "is_remote_frame", False)
            or getattr(msg, "is_error_frame", False) or getattr(msg, "is_fd", False)):
        return Rejection(RejectKind.NOT_CLASSIC_DATA_FRAME, arb, "extended/remote/error/FD")
    if arb not in allowed_ids:
        return Rejection(RejectKind.UNKNOWN_ID, arb, f"id {arb}")
    data = getattr(msg, "data", None)
    n = len(data) if data is not None else -1
    if n != FEEDBACK_DLC or getattr(msg, "dlc", n) != n:
        return Rejection(RejectKind.WRONG_DLC, arb,
                         f"dlc {getattr(msg, 'dlc', '?')} with {n} data bytes, expected 6")
    return None


_TRIPLET = struct.Struct("<3h")
_VELOCITY_IDS = (ID_RIGHT_VELOCITY, ID_LEFT_VELOCITY)
_TORQUE_IDS = (ID_RIGHT_TORQUE, ID_LEFT_TORQUE, ID_RIGHT_MOTOR_TORQUE, ID_LEFT_MOTOR_TORQUE)


def _safe_id(msg: object) -> int:
    try:
        return int(getattr(msg, "arbitration_id", -1))
    except Exception:  # a broken frame object still gets counted
        return -1


def decode_feedback_frame(msg: CanFrameLike) -> FeedbackFrame | Rejection:
    """Decode one high-resolution frame (50-59). Never raises."""
    try:
        return _decode_feedback_frame(msg)
    except Exception as exc:  # untrusted input must never escape as an exception
        return Rejection(RejectKind.BAD_VALUE, _safe_id(msg),
                         f"undecodable: {type(exc).__name__}")


def _decode_feedback_frame(msg: CanFrameLike) -> FeedbackFrame | Rejection:
    bad = _frame_shape_rejection(msg, FEEDBACK_IDS)
    if bad is not None:
        return bad
    arb = msg.arbitration_id
    data = bytes(msg.data)
    if arb <= ID_LEFT_MOTOR_TORQUE:
        raw = _TRIPLET.unpack(data)
        values = (raw[0] / 10.0, raw[1] / 10.0, raw[2] / 10.0)
        if arb in (ID_RIGHT_ANGLE, ID_LEFT_ANGLE):
            base = 0 if arb == ID_RIGHT_ANGLE else 3
            for j, v in enumerate(values):
                lo = PHYSICAL_MIN_ANGLE_DEG[base + j] - ANGLE_TOLERANCE_DEG
                hi = PHYSICAL_MAX_ANGLE_DEG[base + j] + ANGLE_TOLERANCE_DEG
                if not lo <= v <= hi:
                    return Rejection(RejectKind.ANGLE_OUT_OF_RANGE, arb,
                                     f"{JOINT_NAMES[base + j]} {v:g} deg")
        elif arb in _VELOCITY_IDS:
            if any(abs(v) > MAX_PLAUSIBLE_VELOCITY_DEG_S for v in values):
                return Rejection(RejectKind.VELOCITY_OUT_OF_RANGE, arb, f"{values} deg/s")
        elif arb in _TORQUE_IDS and any(abs(v) > MAX_PLAUSIBLE_TORQUE_NM for v in values):
            return Rejection(RejectKind.TORQUE_OUT_OF_RANGE, arb, f"{values} N·m")
        return LegTriplet(arb, values)
    if arb == ID_FOOT_SWITCHES:
        return FootSwitches((data[0], data[1], data[2], data[3]), data[4] / 10.0, data[5])
    # ID_STATUS
    minutes, seconds, centis = data[3], data[4], data[5]
    if seconds >= 60 or centis >= 100:
        return Rejection(RejectKind.RUN_TIME_OUT_OF_RANGE, arb,
                         f"run time {minutes}:{seconds}.{centis}")
    return Status(data[0], data[1], data[2], minutes * 60.0 + seconds + centis / 100.0)


# --- host command decoding (simulator side, equally untrusted) --------------------------


@dataclass(frozen=True, slots=True)
class ControlTypeCommand:
    types: tuple[ControlType, ...]


@dataclass(frozen=True, slots=True)
class PositionSetpointCommand:
    setpoint_deg: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class AcceptedAnglesCommand:
    is_max: bool
    angles_deg: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class CommunicationModeCommand:
    mode: CommunicationMode


HostCommand = (ControlTypeCommand | PositionSetpointCommand | AcceptedAnglesCommand
               | CommunicationModeCommand)


def decode_host_command(msg: CanFrameLike) -> HostCommand | Rejection:
    """Decode a host command (71, 72, 75, 80, 85) as the exoskeleton would. Never raises."""
    try:
        bad = _frame_shape_rejection(msg, HOST_COMMAND_IDS)
        if bad is not None:
            return bad
        arb = msg.arbitration_id
        data = bytes(msg.data)
        if arb == ID_CONTROL_TYPE:
            try:
                types = tuple(ControlType(b) for b in data)
            except ValueError:
                return Rejection(RejectKind.BAD_VALUE, arb, f"control types {list(data)}")
            is_task = [t == ControlType.TASK_CONTROLLER for t in types]
            if any(is_task) and not all(is_task):
                return Rejection(RejectKind.BAD_VALUE, arb, "type 7 on only some joints")
            return ControlTypeCommand(types)
        if arb == ID_POSITION_SETPOINT:
            return PositionSetpointCommand(struct.unpack("<6b", data))
        if arb in (ID_MIN_ANGLES_ACCEPTED, ID_MAX_ANGLES_ACCEPTED):
            return AcceptedAnglesCommand(arb == ID_MAX_ANGLES_ACCEPTED,
                                         struct.unpack("<6b", data))
        try:
            return CommunicationModeCommand(CommunicationMode(data[0]))
        except ValueError:
            return Rejection(RejectKind.BAD_VALUE, arb, f"communication mode {data[0]}")
    except Exception as exc:  # untrusted input
        return Rejection(RejectKind.BAD_VALUE, _safe_id(msg),
                         f"undecodable: {type(exc).__name__}")


# --- burst assembly --------------------------------------------------------------------


def _readonly(values: Sequence[float]) -> npt.NDArray[np.float64]:
    arr = np.array(values, dtype=np.float64)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, slots=True, eq=False)
class Feedback:
    """One complete, consistent status burst (frames 50-59 of one 10 ms cycle).

    Only ``BurstAssembler`` makes these, and only from a burst in which every frame 50-58
    arrived exactly once, every frame decoded, and frame 59 closed it. The arrays are
    read-only, so a snapshot handed to the motion loop cannot be changed behind its back.
    """

    angles_deg: npt.NDArray[np.float64]
    velocities_deg_s: npt.NDArray[np.float64]
    torques_nm: npt.NDArray[np.float64]
    motor_torques_nm: npt.NDArray[np.float64]
    foot_switches: tuple[int, int, int, int]
    battery_v: float
    trigger_input: int
    exo_state: int
    app_command: int
    trigger_counter: int
    run_time_s: float
    timestamp_s: float  # receive time of frame 59 (the bus's clock)
    burst_span_s: float  # frame 59 time minus the first frame's time

    @property
    def failed_joint(self) -> int | None:
        return failed_joint(self.exo_state)


@dataclass
class BurstAssembler:
    """Collects frames 50-59 into ``Feedback``; discards any burst that is not clean.

    A burst runs from the first feedback frame after the previous frame 59 up to and
    including the next frame 59. Any rejected frame taints the whole burst (no partial
    update); an ID seen twice means two cycles got mixed (a lost frame 59), and a frame 59
    before all of 50-58 means frames were lost. Each such burst yields one ``Rejection``.
    """

    _frames: dict[int, FeedbackFrame] = field(default_factory=dict)
    _tainted: RejectKind | None = None
    _first_timestamp_s: float | None = None

    def reset(self) -> None:
        self._frames.clear()
        self._tainted = None
        self._first_timestamp_s = None

    def add(self, msg: CanFrameLike, timestamp_s: float
            ) -> Feedback | Rejection | list[Rejection] | None:
        """Feed one received frame.

        Returns ``Feedback`` when a clean burst completes, a ``Rejection`` (or the frame's
        rejection plus the burst's) when something was discarded, else None.
        """
        decoded = decode_feedback_frame(msg)
        arb = int(getattr(msg, "arbitration_id", -1))
        if self._first_timestamp_s is None:
            self._first_timestamp_s = timestamp_s
        if isinstance(decoded, Rejection):
            if decoded.kind in (RejectKind.UNKNOWN_ID, RejectKind.NOT_CLASSIC_DATA_FRAME):
                # Not part of any burst (e.g. software filtering off): count, do not taint.
                if not self._frames and self._tainted is None:
                    self._first_timestamp_s = None
                return decoded
            self._tainted = self._tainted or decoded.kind
            if arb == ID_STATUS:
                # A broken frame 59 still ends the cycle: report and start afresh.
                self.reset()
                return [decoded, Rejection(RejectKind.BURST_TAINTED, arb, decoded.kind.value)]
            return decoded
        if arb in self._frames:
            self._tainted = self._tainted or RejectKind.BURST_DUPLICATE
        self._frames[arb] = decoded
        if not isinstance(decoded, Status):
            return None
        return self._close(decoded, timestamp_s)

    def _close(self, status: Status, timestamp_s: float) -> Feedback | Rejection:
        frames, tainted, first = self._frames, self._tainted, self._first_timestamp_s
        self._frames = {}
        self.reset()
        if tainted is RejectKind.BURST_DUPLICATE:
            return Rejection(RejectKind.BURST_DUPLICATE, ID_STATUS, "an id twice in one burst")
        if tainted is not None:
            return Rejection(RejectKind.BURST_TAINTED, ID_STATUS, tainted.value)
        missing = [i for i in FEEDBACK_IDS if i not in frames]
        if missing:
            return Rejection(RejectKind.BURST_INCOMPLETE, ID_STATUS, f"missing {missing}")
        t = {i: frames[i] for i in FEEDBACK_IDS[:8]}
        legs = [f.values for f in t.values() if isinstance(f, LegTriplet)]
        foot = frames[ID_FOOT_SWITCHES]
        assert isinstance(foot, FootSwitches)  # by construction: decoder maps id 58 to it
        return Feedback(
            angles_deg=_readonly(legs[0] + legs[1]),
            velocities_deg_s=_readonly(legs[2] + legs[3]),
            torques_nm=_readonly(legs[4] + legs[5]),
            motor_torques_nm=_readonly(legs[6] + legs[7]),
            foot_switches=foot.switches,
            battery_v=foot.battery_v,
            trigger_input=foot.trigger_input,
            exo_state=status.exo_state,
            app_command=status.app_command,
            trigger_counter=status.trigger_counter,
            run_time_s=status.run_time_s,
            timestamp_s=timestamp_s,
            burst_span_s=max(0.0, timestamp_s - (first if first is not None else timestamp_s)),
        )


@dataclass
class RejectionCounter:
    """Counts rejections per kind; ``add`` says True the first time a kind is seen, so the
    caller logs once per kind instead of flooding the log at 1 kHz of garbage."""

    counts: dict[RejectKind, int] = field(default_factory=dict)

    def add(self, rejection: Rejection) -> bool:
        n = self.counts.get(rejection.kind, 0)
        self.counts[rejection.kind] = n + 1
        return n == 0

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def as_dict(self) -> dict[str, int]:
        return {k.value: v for k, v in sorted(self.counts.items(), key=lambda kv: kv[0].value)}
