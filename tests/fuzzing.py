"""Fuzz harnesses shared by the tests (10^5 inputs each, in ``make test``) and ``make fuzz``
(10^6 each, ``benchmarks/fuzz.py``): the same generators, oracles and loops at two sizes.

Intent socket: random bytes, random JSON and mutated well-formed messages, sent through a
real Unix datagram socket into the real ``IntentServer``. CAN: random and mutated feedback
bursts through the real ``BurstAssembler``, random frames through the simulator's host-command
decoder. Each oracle is written independently of the decoder it checks.

"Motions caused" counts inputs that would have moved the exoskeleton although they were not a
well-formed command: an intent from garbage, an accepted datagram that is not exactly a
well-formed message, a ``Feedback`` built from a frame outside the reference ranges, or a host
command with a value the reference does not allow. It must be 0.
"""

from __future__ import annotations

import json
import logging
import random
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can

from appliance.can import h3_protocol as p
from appliance.runtime.intent_protocol import KNOWN_INTENTS, Message, encode_message
from appliance.runtime.intent_socket import IntentSender, IntentServer

CAP = 512
BATCH = 8  # below net.unix.max_dgram_qlen (10): the sender never blocks

_KEYS = ["v", "type", "intent", "seq", "t", "confidence", "source", "x", "", "V", "type "]
_ATOMS: list[Any] = [0, 1, -1, 2, 1.0, 0.5, 1e308, -0.0, 2**63, True, False, None, "", "walk",
                     "intent", "heartbeat", "reset", "voice", "stand", "sit", "jump", [], {},
                     "\u0000", "é", "a" * 300]


def _random_bytes(rng: random.Random) -> bytes:
    n = rng.choice([0, 1, 2, 5, 16, 64, 200, 511, 512, 513, 700, rng.randrange(0, 700)])
    return rng.randbytes(n)


def _random_value(rng: random.Random, depth: int = 0) -> Any:
    r = rng.random()
    if depth < 3 and r < 0.15:
        return [_random_value(rng, depth + 1) for _ in range(rng.randrange(4))]
    if depth < 3 and r < 0.3:
        return {rng.choice(_KEYS): _random_value(rng, depth + 1) for _ in range(rng.randrange(8))}
    if r < 0.5:
        return rng.choice(_ATOMS)
    if r < 0.7:
        return rng.uniform(-1e6, 1e6)
    if r < 0.85:
        return rng.randrange(-(2**70), 2**70)
    return "".join(chr(rng.randrange(32, 0x2FF)) for _ in range(rng.randrange(12)))


def _random_json(rng: random.Random) -> bytes:
    body = {rng.choice(_KEYS): _random_value(rng) for _ in range(rng.randrange(9))}
    return json.dumps(body if rng.random() < 0.9 else _random_value(rng)).encode()[:700]


def _valid(rng: random.Random, seq: int) -> bytes:
    kind = rng.choice(["intent", "intent", "heartbeat", "reset"])
    if kind == "intent":
        msg = Message(kind, seq, time.monotonic(), "voice", rng.choice(sorted(KNOWN_INTENTS)),
                      round(rng.random(), 3))
    else:
        msg = Message(kind, seq, time.monotonic(), "voice")
    return encode_message(msg)


def _mutate(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    op = rng.randrange(9)
    if op == 0 and b:  # bit flips
        for _ in range(rng.randrange(1, 4)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif op == 1 and b:  # delete a span
        i = rng.randrange(len(b))
        del b[i:i + rng.randrange(1, 8)]
    elif op == 2:  # insert junk
        i = rng.randrange(len(b) + 1)
        b[i:i] = rng.randbytes(rng.randrange(1, 8))
    elif op == 3:  # truncate
        b = b[: rng.randrange(len(b) + 1)]
    elif op == 4:  # replace one field's value with something random
        body = json.loads(data)
        body[rng.choice(sorted(body))] = _random_value(rng)
        b = bytearray(json.dumps(body).encode())
    elif op == 5:  # add or drop a key
        body = json.loads(data)
        if rng.random() < 0.5:
            body.pop(rng.choice(sorted(body)))
        else:
            body[rng.choice(_KEYS)] = _random_value(rng)
        b = bytearray(json.dumps(body).encode())
    elif op == 6:  # duplicate a key textually
        b = bytearray(data[:-1] + b',"intent":"walk"}')
    elif op == 7:  # pad past the size cap
        b = bytearray(data + b" " * rng.randrange(CAP - len(data) - 5, CAP))
    else:  # splice two messages
        b = bytearray(data + data[rng.randrange(len(data)):])
    return bytes(b)


def _matches_what_was_sent(data: bytes, msg: Message) -> bool:
    """Independent check of an accepted datagram: the sent JSON *is* this message."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return False
    if len(data) > CAP or any(tok in text for tok in ("NaN", "Infinity")):
        return False
    try:
        sent = json.loads(text)
    except ValueError:
        return False
    if not isinstance(sent, dict):
        return False
    canonical = json.loads(encode_message(msg))
    if set(sent) != set(canonical):
        return False
    for key, value in canonical.items():
        got = sent[key]
        if isinstance(got, bool) != isinstance(value, bool) or got != value:
            return False
    return msg.type != "intent" or msg.intent in KNOWN_INTENTS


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


def _mutate_frame(rng: random.Random, m: can.Message) -> can.Message:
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


@dataclass
class SocketFuzzReport:
    sent: int = 0
    elapsed_s: float = 0.0
    accepted_from_garbage: int = 0
    accepted_not_well_formed: int = 0
    accepted_mutations: int = 0  # mutations that are still a well-formed message
    accepted_total: int = 0
    refusals: dict[str, int] = field(default_factory=dict)
    refused_total: int = 0
    still_works: bool = False

    @property
    def motions_caused(self) -> int:
        return self.accepted_from_garbage + self.accepted_not_well_formed


def fuzz_intent_socket(path: Path, n_random_bytes: int, n_random_json: int, n_mutated: int,
                       seed: int) -> SocketFuzzReport:
    """Send the inputs through a real socket; a crash propagates (it is a failure)."""
    logging.getLogger("appliance.runtime.intent_socket").setLevel(logging.ERROR)
    rng = random.Random(seed)
    rep = SocketFuzzReport()
    t0 = time.perf_counter()
    with IntentServer(path, max_message_bytes=CAP, max_intent_age_s=5.0) as server, \
            IntentSender(path, "fuzz") as sender:

        def run(category: str, datagrams: list[bytes]) -> None:
            for data in datagrams:
                sender.send_raw(data)
            rep.sent += len(datagrams)
            got = server.receive(max_datagrams=len(datagrams) + 1)
            if category == "garbage":
                rep.accepted_from_garbage += len(got)
            elif category == "mutated":
                # Which datagram produced which message is unknown within a batch; any
                # accepted message must equal one of the batch's datagrams exactly.
                for msg in got:
                    if any(_matches_what_was_sent(d, msg) for d in datagrams):
                        rep.accepted_mutations += 1
                    else:
                        rep.accepted_not_well_formed += 1
            else:  # random JSON objects: only an exact well-formed message may pass
                rep.accepted_not_well_formed += sum(
                    not any(_matches_what_was_sent(d, msg) for d in datagrams) for msg in got)

        for _ in range(n_random_bytes // BATCH):
            run("garbage", [_random_bytes(rng) for _ in range(BATCH)])
        for _ in range(n_random_json // BATCH):
            run("json", [_random_json(rng) for _ in range(BATCH)])
        seq = 0
        for _ in range(n_mutated // BATCH):
            batch = []
            for _ in range(BATCH):
                seq += 1
                batch.append(_mutate(rng, _valid(rng, seq)))
            run("mutated", batch)
        # The server still works after all that.
        sender.send_intent("stop")
        rep.still_works = [m.intent for m in server.receive()] == ["stop"]
        rep.refusals = dict(sorted(server.rejections.counts.items()))
        rep.refused_total = server.rejections.total
        rep.accepted_total = server.accepted_count - 1
    rep.elapsed_s = time.perf_counter() - t0
    return rep


@dataclass
class FeedbackFuzzReport:
    sent: int = 0
    elapsed_s: float = 0.0
    produced: int = 0  # Feedback records built
    clean_bursts: int = 0  # bursts the oracle calls clean
    feedback_from_invalid: int = 0  # Feedback built from frames the oracle rejects
    unused: int = 0
    counter: p.RejectionCounter = field(default_factory=p.RejectionCounter)

    @property
    def motions_caused(self) -> int:
        return self.feedback_from_invalid


def fuzz_feedback_decoder(n_frames: int, seed: int) -> FeedbackFuzzReport:
    rng = random.Random(seed)
    asm = p.BurstAssembler()
    rep = FeedbackFuzzReport()
    burst_ok = True
    seen_ids: set[int] = set()
    t0 = time.perf_counter()

    def account(result: object) -> None:
        results = result if isinstance(result, list) else [result]
        for r in results:
            if r is None:
                continue
            if isinstance(r, p.Feedback):
                rep.produced += 1
            else:
                assert isinstance(r, p.Rejection), r
                rep.counter.add(r)
                rep.unused += 1

    while rep.sent < n_frames:
        mode = rng.random()
        if mode < 0.3:  # pure random frame on a feedback id, any length
            m = can.Message(arbitration_id=rng.randrange(50, 60),
                            data=rng.randbytes(rng.randint(0, 8)), is_extended_id=False)
            frames = [m]
        else:  # a burst with some frames mutated
            frames = [can.Message(arbitration_id=a, data=_clean_payload(rng, a),
                                  is_extended_id=False) for a in range(50, 60)]
            rate = rng.choice([0.0, 0.05, 0.3])
            frames = [_mutate_frame(rng, f) if rng.random() < rate else f for f in frames]
        for m in frames:
            before = rep.produced
            account(asm.add(m, rep.sent * 1e-4))
            rep.sent += 1
            # independent oracle for what a Feedback may be built from
            if _frame_is_valid(m):
                burst_ok = burst_ok and m.arbitration_id not in seen_ids
                seen_ids.add(m.arbitration_id)
            elif m.arbitration_id in range(50, 60) and not m.is_extended_id:
                burst_ok = False
            closes = (m.arbitration_id == 59 and not m.is_extended_id
                      and not m.is_remote_frame)
            if rep.produced > before:
                if closes and burst_ok and seen_ids == set(range(50, 60)):
                    rep.clean_bursts += 1
                else:
                    rep.feedback_from_invalid += 1
            if closes:
                seen_ids, burst_ok = set(), True
    rep.elapsed_s = time.perf_counter() - t0
    return rep


@dataclass
class HostCommandFuzzReport:
    sent: int = 0
    elapsed_s: float = 0.0
    decoded: int = 0
    bad_decoded: int = 0  # decoded with a value or on an id the reference does not allow
    counter: p.RejectionCounter = field(default_factory=p.RejectionCounter)

    @property
    def motions_caused(self) -> int:
        return self.bad_decoded


def fuzz_host_command_decoder(n_frames: int, seed: int) -> HostCommandFuzzReport:
    """The simulator decodes host frames as untrusted too: never raises, and a decoded
    command only ever carries values the reference allows."""
    rng = random.Random(seed)
    rep = HostCommandFuzzReport()
    t0 = time.perf_counter()
    for _ in range(n_frames):
        arb = rng.choice([71, 72, 75, 80, 85, rng.randrange(0, 0x800)])
        m = can.Message(arbitration_id=arb, data=rng.randbytes(rng.choice([6, 6, 6, 0, 5, 8])),
                        is_extended_id=rng.random() < 0.05, check=False)
        r = p.decode_host_command(m)
        rep.sent += 1
        if isinstance(r, p.Rejection):
            rep.counter.add(r)
            continue
        rep.decoded += 1
        ok = m.arbitration_id in p.HOST_COMMAND_IDS and len(m.data) == 6
        if isinstance(r, p.ControlTypeCommand):
            ok = ok and all(int(t) in (0, 1, 2, 3, 5, 6, 7) for t in r.types)
        elif isinstance(r, p.CommunicationModeCommand):
            ok = ok and int(r.mode) in (0, 1, 2, 3)
        rep.bad_decoded += not ok
    rep.elapsed_s = time.perf_counter() - t0
    return rep
