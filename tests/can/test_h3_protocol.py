"""Exo-H3 codec: byte layouts from the reference, round trips, refusals and rejections."""

from __future__ import annotations

import math
import struct

import can
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from appliance.can import h3_protocol as p


def msg(arb: int, data: bytes | list[int], **kw: object) -> can.Message:
    return can.Message(arbitration_id=arb, data=bytes(data), is_extended_id=False, **kw)


def burst(angles=(0.0,) * 6, velocities=(0.0,) * 6, torques=(0.0,) * 6, motor=(0.0,) * 6,
          feet=(0, 0, 0, 0), battery_v=19.2, state=0, run_time_s=1.5) -> list[can.Message]:
    frames = [
        p.encode_leg_triplet(50, *angles[:3]), p.encode_leg_triplet(51, *angles[3:]),
        p.encode_leg_triplet(52, *velocities[:3]), p.encode_leg_triplet(53, *velocities[3:]),
        p.encode_leg_triplet(54, *torques[:3]), p.encode_leg_triplet(55, *torques[3:]),
        p.encode_leg_triplet(56, *motor[:3]), p.encode_leg_triplet(57, *motor[3:]),
        p.encode_foot_switches(feet, battery_v), p.encode_status(state, run_time_s),
    ]
    return [msg(f.arbitration_id, f.data) for f in frames]


# --- host frames: byte layout ------------------------------------------------------------

def test_position_setpoint_layout_is_six_signed_bytes_in_joint_order() -> None:
    f = p.encode_position_setpoint([10.4, -3.5, 3.5, 99.6, 0.0, -25.2])
    assert f.arbitration_id == 72
    assert f.data == struct.pack("<6b", 10, -4, 4, 100, 0, -25)


@pytest.mark.parametrize("bad", [128.0, -129.0, 127.5, -128.5, math.nan, math.inf, -math.inf])
def test_position_setpoint_refuses_instead_of_saturating(bad: float) -> None:
    with pytest.raises(p.EncodeError):
        p.encode_position_setpoint([0, 0, bad, 0, 0, 0])


def test_position_setpoint_edges_of_int8_are_encoded() -> None:
    assert p.encode_position_setpoint([127.4, -128.4, 0, 0, 0, 0]).data[:2] == bytes([127, 128])


def test_position_setpoint_needs_exactly_six() -> None:
    with pytest.raises(p.EncodeError):
        p.encode_position_setpoint([0.0] * 5)
    with pytest.raises(p.EncodeError):
        p.encode_position_setpoint(["x"] * 6)  # type: ignore[list-item]


def test_control_type_layout() -> None:
    assert p.encode_control_type(p.ControlType.STOPPED) == p.Frame(71, bytes([5] * 6))
    f = p.encode_control_type([1, 1, 5, 1, 1, 5])
    assert f.data == bytes([1, 1, 5, 1, 1, 5])


@pytest.mark.parametrize("bad", [[4] * 6, [8] * 6, [7, 7, 7, 7, 7, 1], [1] * 5, [True] * 6])
def test_control_type_refusals(bad: list[int]) -> None:
    with pytest.raises(p.EncodeError):
        p.encode_control_type(bad)


def test_accepted_angles_layout() -> None:
    assert p.encode_min_angles_accepted([-25, 0, -25, -25, 0, -25]) == p.Frame(
        75, struct.pack("<6b", -25, 0, -25, -25, 0, -25))
    assert p.encode_max_angles_accepted([100, 100, 25, 100, 100, 25]) == p.Frame(
        80, struct.pack("<6b", 100, 100, 25, 100, 100, 25))
    with pytest.raises(p.EncodeError):
        p.encode_max_angles_accepted([100.5, 100, 25, 100, 100, 25])
    with pytest.raises(p.EncodeError):
        p.encode_min_angles_accepted([-129, 0, 0, 0, 0, 0])


def test_communication_mode_layout() -> None:
    assert p.encode_communication_mode(3) == p.Frame(85, bytes([3, 0, 0, 0, 0, 0]))
    with pytest.raises(p.EncodeError):
        p.encode_communication_mode(4)


# --- host frames: round trips through the simulator-side decoder -------------------------

@given(st.lists(st.floats(min_value=-128.49, max_value=127.49), min_size=6, max_size=6))
def test_setpoint_round_trip_is_within_half_a_degree(q: list[float]) -> None:
    decoded = p.decode_host_command(msg(72, p.encode_position_setpoint(q).data))
    assert isinstance(decoded, p.PositionSetpointCommand)
    for sent, got in zip(q, decoded.setpoint_deg, strict=True):
        assert abs(sent - got) <= 0.5
        assert got == p.round_half_away_from_zero(sent)


@given(st.lists(st.sampled_from([0, 1, 2, 3, 5, 6]), min_size=6, max_size=6))
def test_control_type_round_trip(types: list[int]) -> None:
    decoded = p.decode_host_command(msg(71, p.encode_control_type(types).data))
    assert isinstance(decoded, p.ControlTypeCommand)
    assert [int(t) for t in decoded.types] == types


@given(st.lists(st.integers(-128, 127), min_size=6, max_size=6), st.booleans())
def test_accepted_angles_round_trip(angles: list[int], is_max: bool) -> None:
    enc = p.encode_max_angles_accepted if is_max else p.encode_min_angles_accepted
    decoded = p.decode_host_command(msg(enc(angles).arbitration_id, enc(angles).data))
    assert decoded == p.AcceptedAnglesCommand(is_max, tuple(angles))


def test_host_command_decoder_rejects_bad_frames() -> None:
    assert p.decode_host_command(msg(71, [9] * 6)).kind is p.RejectKind.BAD_VALUE
    assert p.decode_host_command(msg(85, [7, 0, 0, 0, 0, 0])).kind is p.RejectKind.BAD_VALUE
    assert p.decode_host_command(msg(72, [0] * 5)).kind is p.RejectKind.WRONG_DLC
    assert p.decode_host_command(msg(73, [0] * 6)).kind is p.RejectKind.UNKNOWN_ID


# --- feedback frames: byte layout --------------------------------------------------------

def test_leg_triplet_layout_is_int16_le_tenths() -> None:
    f = p.encode_leg_triplet(50, 12.3, -4.5, 0.1)
    assert f.data == struct.pack("<3h", 123, -45, 1)
    decoded = p.decode_feedback_frame(msg(50, f.data))
    assert decoded == p.LegTriplet(50, (12.3, -4.5, 0.1))


def test_foot_switch_and_battery_layout() -> None:
    raw = bytes([1, 0, 1, 1, 192, 7])
    decoded = p.decode_feedback_frame(msg(58, raw))
    assert decoded == p.FootSwitches((1, 0, 1, 1), 19.2, 7)
    assert p.encode_foot_switches((1, 0, 1, 1), 19.2, 7).data == raw


def test_status_layout_state_and_run_time() -> None:
    raw = bytes([16, 2, 3, 1, 30, 25])  # seated, app 2, trigger 3, 1 min 30.25 s
    decoded = p.decode_feedback_frame(msg(59, raw))
    assert decoded == p.Status(16, 2, 3, 90.25)
    assert p.encode_status(16, 90.25, 2, 3).data == raw


@given(st.floats(-30, 105), st.floats(-5, 105), st.floats(-30, 30))
def test_angle_round_trip_to_a_tenth(hip: float, knee: float, ankle: float) -> None:
    values = [hip, knee, ankle]
    d = p.decode_feedback_frame(msg(50, p.encode_leg_triplet(50, *values).data))
    assert isinstance(d, p.LegTriplet)
    assert all(abs(a - b) <= 0.05 + 1e-9 for a, b in zip(values, d.values, strict=True))


def test_state_codes() -> None:
    assert p.failed_joint(21) == 0 and p.failed_joint(26) == 5
    assert p.failed_joint(19) is None and p.failed_joint(27) is None
    assert p.ExoState.SEATED == 16 and p.ExoState.STANDING_UP == 14


# --- feedback frames: rejections ----------------------------------------------------------

@pytest.mark.parametrize(
    ("arb", "data", "kind", "kw"),
    [
        (50, [0] * 5, p.RejectKind.WRONG_DLC, {}),
        (50, [0] * 8, p.RejectKind.WRONG_DLC, {}),
        (59, [], p.RejectKind.WRONG_DLC, {}),
        (60, [0] * 6, p.RejectKind.UNKNOWN_ID, {}),
        (50, [0] * 6, p.RejectKind.NOT_CLASSIC_DATA_FRAME, {"is_remote_frame": True}),
        (50, struct.pack("<3h", 1100, 0, 0), p.RejectKind.ANGLE_OUT_OF_RANGE, {}),  # hip 110
        (51, struct.pack("<3h", 0, -80, 0), p.RejectKind.ANGLE_OUT_OF_RANGE, {}),  # knee -8
        (51, struct.pack("<3h", 0, 0, 330), p.RejectKind.ANGLE_OUT_OF_RANGE, {}),  # ankle 33
        (52, struct.pack("<3h", 0, 20000, 0), p.RejectKind.VELOCITY_OUT_OF_RANGE, {}),
        (57, struct.pack("<3h", 0, 0, -3000), p.RejectKind.TORQUE_OUT_OF_RANGE, {}),
        (59, [0, 0, 0, 0, 60, 0], p.RejectKind.RUN_TIME_OUT_OF_RANGE, {}),
        (59, [0, 0, 0, 0, 0, 100], p.RejectKind.RUN_TIME_OUT_OF_RANGE, {}),
    ],
)
def test_feedback_rejections(arb: int, data: list[int] | bytes, kind: p.RejectKind,
                             kw: dict[str, bool]) -> None:
    decoded = p.decode_feedback_frame(msg(arb, data, **kw))
    assert isinstance(decoded, p.Rejection)
    assert decoded.kind is kind


def test_dlc_disagreeing_with_payload_is_rejected() -> None:
    m = can.Message(arbitration_id=50, data=bytes(6), dlc=8, is_extended_id=False, check=False)
    assert p.decode_feedback_frame(m).kind is p.RejectKind.WRONG_DLC


def test_extended_id_50_is_not_frame_50() -> None:
    m = can.Message(arbitration_id=50, data=bytes(6), is_extended_id=True)
    assert p.decode_feedback_frame(m).kind is p.RejectKind.NOT_CLASSIC_DATA_FRAME


def test_decoder_does_not_raise_on_a_broken_object() -> None:
    class Broken:
        arbitration_id = 50
        data = None
        dlc = 6

    assert isinstance(p.decode_feedback_frame(Broken()), p.Rejection)  # type: ignore[arg-type]


# --- burst assembly -----------------------------------------------------------------------

def feed(asm: p.BurstAssembler, frames: list[can.Message], t0: float = 0.0) -> list[object]:
    out = []
    for i, m in enumerate(frames):
        r = asm.add(m, t0 + i * 1e-4)
        if isinstance(r, list):
            out.extend(r)
        elif r is not None:
            out.append(r)
    return out


def test_clean_burst_gives_one_read_only_feedback() -> None:
    angles = (10.0, 20.0, -5.0, 30.0, 40.0, 5.0)
    out = feed(p.BurstAssembler(), burst(angles=angles, velocities=(1, 2, 3, 4, 5, 6),
                                         feet=(1, 0, 0, 1), battery_v=18.5, state=16))
    assert len(out) == 1
    fb = out[0]
    assert isinstance(fb, p.Feedback)
    np.testing.assert_allclose(fb.angles_deg, angles)
    np.testing.assert_allclose(fb.velocities_deg_s, [1, 2, 3, 4, 5, 6])
    assert fb.foot_switches == (1, 0, 0, 1) and fb.battery_v == 18.5 and fb.exo_state == 16
    assert fb.run_time_s == 1.5 and fb.timestamp_s == pytest.approx(9e-4)
    with pytest.raises(ValueError):
        fb.angles_deg[0] = 0.0


def test_order_inside_a_burst_does_not_matter_but_59_closes_it() -> None:
    frames = burst()
    out = feed(p.BurstAssembler(), [*reversed(frames[:9]), frames[9]])
    assert len(out) == 1 and isinstance(out[0], p.Feedback)


def test_missing_frame_gives_incomplete_and_no_feedback() -> None:
    frames = burst()
    del frames[5]
    out = feed(p.BurstAssembler(), frames)
    assert [r.kind for r in out] == [p.RejectKind.BURST_INCOMPLETE]  # type: ignore[attr-defined]


def test_one_bad_frame_taints_the_whole_burst_then_next_burst_is_clean() -> None:
    asm = p.BurstAssembler()
    frames = burst()
    frames[0] = msg(50, struct.pack("<3h", 2000, 0, 0))  # hip 200 deg
    out = feed(asm, frames)
    kinds = [r.kind for r in out]  # type: ignore[attr-defined]
    assert kinds == [p.RejectKind.ANGLE_OUT_OF_RANGE, p.RejectKind.BURST_TAINTED]
    again = feed(asm, burst(angles=(1,) * 6))
    assert len(again) == 1 and isinstance(again[0], p.Feedback)


def test_lost_status_frame_mixes_cycles_and_is_rejected_as_duplicate() -> None:
    asm = p.BurstAssembler()
    first = burst(angles=(1,) * 6)[:9]  # frame 59 of this cycle lost
    out = feed(asm, first + burst(angles=(2,) * 6))
    assert [r.kind for r in out] == [p.RejectKind.BURST_DUPLICATE]  # type: ignore[attr-defined]


def test_broken_status_frame_ends_the_burst() -> None:
    asm = p.BurstAssembler()
    frames = burst()
    frames[9] = msg(59, [0] * 3)
    kinds = [r.kind for r in feed(asm, frames)]  # type: ignore[attr-defined]
    assert kinds == [p.RejectKind.WRONG_DLC, p.RejectKind.BURST_TAINTED]
    assert isinstance(feed(asm, burst())[0], p.Feedback)


def test_rejection_counter_says_first_once_per_kind() -> None:
    c = p.RejectionCounter()
    r = p.Rejection(p.RejectKind.WRONG_DLC, 50, "")
    assert c.add(r) is True
    assert c.add(r) is False
    assert c.add(p.Rejection(p.RejectKind.UNKNOWN_ID, 60, "")) is True
    assert c.as_dict() == {"unknown_id": 1, "wrong_dlc": 2} and c.total == 3


@given(st.integers(0, 0x7FF), st.binary(max_size=8), st.booleans())
def test_decoders_never_raise(arb: int, data: bytes, extended: bool) -> None:
    m = can.Message(arbitration_id=arb, data=data, is_extended_id=extended)
    fb = p.decode_feedback_frame(m)
    assert isinstance(fb, p.Rejection | p.LegTriplet | p.FootSwitches | p.Status)
    assert isinstance(fb, p.Rejection) or (arb in range(50, 60) and len(data) == 6
                                           and not extended)
    host = p.decode_host_command(m)
    assert isinstance(host, p.Rejection) or arb in p.HOST_COMMAND_IDS
