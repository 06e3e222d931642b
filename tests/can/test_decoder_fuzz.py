"""Fuzz of the feedback decoder: >= 100k random and mutated frames on the feedback IDs.

Garbage must never crash the decoder, never yield a ``Feedback``, and every frame that is
not used must be counted. The oracle is independent of the decoder: a mutated burst is
only allowed to produce a ``Feedback`` if every one of its frames still satisfies the
reference layout and ranges as re-checked here.
"""

from __future__ import annotations

import random
import struct

import can

from appliance.can import h3_protocol as p

N_FRAMES = 120_000


def _clean_payload(rng: random.Random, arb: int) -> bytes:
    if arb in (50, 51):
        lo = [-300, -50, -300]
        hi = [1050, 1050, 300]
        return struct.pack("<3h", *(rng.randint(a, b) for a, b in zip(lo, hi, strict=True)))
    if arb in (52, 53):
        return struct.pack("<3h", *(rng.randint(-3000, 3000) for _ in range(3)))
    if arb in range(54, 58):
        return struct.pack("<3h", *(rng.randint(-1500, 1500) for _ in range(3)))
    if arb == 58:
        return bytes([rng.randint(0, 1) for _ in range(4)] + [rng.randint(150, 220), 0])
    return bytes([0, 0, 0, rng.randint(0, 255), rng.randint(0, 59), rng.randint(0, 99)])


def _frame_is_valid(m: can.Message) -> bool:
    """Independent re-statement of the reference ranges for one frame."""
    if m.is_extended_id or m.is_remote_frame or m.arbitration_id not in range(50, 60):
        return False
    if len(m.data) != 6 or m.dlc != 6:
        return False
    d = bytes(m.data)
    if m.arbitration_id <= 57:
        v = [x / 10 for x in struct.unpack("<3h", d)]
        if m.arbitration_id in (50, 51):
            return -32 <= v[0] <= 107 and -7 <= v[1] <= 107 and -32 <= v[2] <= 32
        if m.arbitration_id in (52, 53):
            return all(abs(x) <= 1000 for x in v)
        return all(abs(x) <= 250 for x in v)
    if m.arbitration_id == 59:
        return d[4] < 60 and d[5] < 100
    return True


def _mutate(rng: random.Random, m: can.Message) -> can.Message:
    data = bytearray(m.data)
    arb = m.arbitration_id
    extended = False
    choice = rng.randrange(7)
    if choice == 0:  # wrong length
        n = rng.choice([0, 1, 2, 3, 4, 5, 7, 8])
        data = bytearray(rng.randbytes(n))
    elif choice == 1:  # random bytes
        data = bytearray(rng.randbytes(6))
    elif choice == 2:  # bit flip
        if data:
            i = rng.randrange(len(data))
            data[i] ^= 1 << rng.randrange(8)
    elif choice == 3:  # extreme int16
        if len(data) == 6:
            data[rng.choice([0, 2, 4])], data[rng.choice([1, 3, 5])] = 0xFF, 0x7F
    elif choice == 4:  # wrong id inside the feedback range (duplicates / missing)
        arb = rng.randrange(50, 60)
    elif choice == 5:
        extended = True
    # choice 6: unchanged
    return can.Message(arbitration_id=arb, data=bytes(data), is_extended_id=extended,
                       check=False)


def test_random_and_mutated_feedback_frames() -> None:
    rng = random.Random(20261212)
    asm = p.BurstAssembler()
    counter = p.RejectionCounter()
    produced = 0
    unused = 0
    sent = 0
    clean_bursts_in = 0
    burst_ok = True
    seen_ids: set[int] = set()

    def account(result: object) -> None:
        nonlocal produced, unused
        results = result if isinstance(result, list) else [result]
        for r in results:
            if r is None:
                continue
            if isinstance(r, p.Feedback):
                produced += 1
            else:
                assert isinstance(r, p.Rejection)
                counter.add(r)
                unused += 1

    while sent < N_FRAMES:
        mode = rng.random()
        if mode < 0.3:  # pure random frame on a feedback id, any length
            m = can.Message(arbitration_id=rng.randrange(50, 60),
                            data=rng.randbytes(rng.randint(0, 8)), is_extended_id=False)
            frames = [m]
        else:  # a burst with some frames mutated
            frames = [can.Message(arbitration_id=a, data=_clean_payload(rng, a),
                                  is_extended_id=False) for a in range(50, 60)]
            rate = rng.choice([0.0, 0.05, 0.3])
            frames = [_mutate(rng, f) if rng.random() < rate else f for f in frames]
        for m in frames:
            before = produced
            account(asm.add(m, sent * 1e-4))
            sent += 1
            # independent oracle for what a Feedback may be built from
            if _frame_is_valid(m):
                burst_ok = burst_ok and m.arbitration_id not in seen_ids
                seen_ids.add(m.arbitration_id)
            elif m.arbitration_id in range(50, 60) and not m.is_extended_id:
                burst_ok = False
            closes = (m.arbitration_id == 59 and not m.is_extended_id
                      and not m.is_remote_frame)
            if produced > before:
                assert closes and burst_ok and seen_ids == set(range(50, 60)), m
                clean_bursts_in += 1
            if closes:
                seen_ids, burst_ok = set(), True

    assert sent >= 100_000
    # Every burst the oracle calls clean became a Feedback, and nothing else did.
    assert produced == clean_bursts_in
    assert produced > 1000, "the fuzz must also exercise the success path"
    assert unused > 10_000
    assert counter.total == unused
    for kind in (p.RejectKind.WRONG_DLC, p.RejectKind.ANGLE_OUT_OF_RANGE,
                 p.RejectKind.VELOCITY_OUT_OF_RANGE, p.RejectKind.TORQUE_OUT_OF_RANGE,
                 p.RejectKind.BURST_TAINTED, p.RejectKind.BURST_DUPLICATE,
                 p.RejectKind.BURST_INCOMPLETE, p.RejectKind.NOT_CLASSIC_DATA_FRAME,
                 p.RejectKind.RUN_TIME_OUT_OF_RANGE):
        assert counter.counts.get(kind, 0) > 0, kind


def test_host_command_decoder_on_random_frames() -> None:
    """The simulator decodes host frames as untrusted too: never raises, and a decoded
    command only ever carries values the reference allows."""
    rng = random.Random(71)
    counter = p.RejectionCounter()
    decoded = 0
    for _ in range(30_000):
        arb = rng.choice([71, 72, 75, 80, 85, rng.randrange(0, 0x800)])
        m = can.Message(arbitration_id=arb, data=rng.randbytes(rng.choice([6, 6, 6, 0, 5, 8])),
                        is_extended_id=rng.random() < 0.05, check=False)
        r = p.decode_host_command(m)
        if isinstance(r, p.Rejection):
            counter.add(r)
            continue
        decoded += 1
        assert m.arbitration_id in p.HOST_COMMAND_IDS and len(m.data) == 6
        if isinstance(r, p.ControlTypeCommand):
            assert all(int(t) in (0, 1, 2, 3, 5, 6, 7) for t in r.types)
        elif isinstance(r, p.CommunicationModeCommand):
            assert int(r.mode) in (0, 1, 2, 3)
    assert decoded > 1000 and counter.total == 30_000 - decoded
    assert counter.counts[p.RejectKind.BAD_VALUE] > 0 and counter.counts[p.RejectKind.WRONG_DLC] > 0
