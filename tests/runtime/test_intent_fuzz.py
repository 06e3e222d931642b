"""Fuzzing the intent socket: 100k+ random and mutated datagrams through a real socket.

Nothing may crash, nothing accepted may differ from a well-formed message, pure garbage may
never yield an intent, and every refusal is counted by kind.
"""

from __future__ import annotations

import json
import logging
import random
import time
from pathlib import Path
from typing import Any

from appliance.runtime.intent_protocol import KNOWN_INTENTS, Message, encode_message
from appliance.runtime.intent_socket import IntentSender, IntentServer

SEED = 20240611
CAP = 512
N_RANDOM_BYTES = 40_000
N_RANDOM_JSON = 20_000
N_MUTATED = 45_000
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


def test_fuzz_intent_socket(tmp_path: Path) -> None:
    logging.getLogger("appliance.runtime.intent_socket").setLevel(logging.ERROR)
    rng = random.Random(SEED)
    path = tmp_path / "intent.sock"
    accepted_from_garbage: list[bytes] = []
    accepted_mutations = 0
    sent = 0
    t0 = time.perf_counter()
    with IntentServer(path, max_message_bytes=CAP, max_intent_age_s=5.0) as server, \
            IntentSender(path, "fuzz") as sender:

        def run(category: str, datagrams: list[bytes]) -> None:
            nonlocal sent, accepted_mutations
            for data in datagrams:
                sender.send_raw(data)
            sent += len(datagrams)
            got = server.receive(max_datagrams=len(datagrams) + 1)
            if category == "garbage" and got:
                accepted_from_garbage.extend(datagrams)
            if category == "mutated":
                # Which datagram produced which message is unknown within a batch; any
                # accepted message must equal one of the batch's datagrams exactly.
                for msg in got:
                    assert any(_matches_what_was_sent(d, msg) for d in datagrams), msg
                accepted_mutations += len(got)

        for _ in range(N_RANDOM_BYTES // BATCH):
            run("garbage", [_random_bytes(rng) for _ in range(BATCH)])
        for _ in range(N_RANDOM_JSON // BATCH):
            run("json", [_random_json(rng) for _ in range(BATCH)])
        seq = 0
        for _ in range(N_MUTATED // BATCH):
            batch = []
            for _ in range(BATCH):
                seq += 1
                batch.append(_mutate(rng, _valid(rng, seq)))
            run("mutated", batch)
        # The server still works after all that.
        sender.send_intent("stop")
        assert [m.intent for m in server.receive()] == ["stop"]

        counts = dict(server.rejections.counts)
        accepted = server.accepted_count
    elapsed = time.perf_counter() - t0

    assert sent >= 100_000
    assert not accepted_from_garbage
    assert accepted - 1 + server.rejections.total == sent, "every datagram accepted or counted"
    assert accepted - 1 == accepted_mutations
    for kind in ("oversize", "empty", "not_utf8", "not_json", "not_object", "duplicate_key",
                 "unknown_field", "missing_field", "bad_version", "bad_field_type",
                 "unknown_intent", "replayed"):
        assert counts.get(kind, 0) > 0, (kind, counts)
    print(f"\nfuzz: {sent} datagrams in {elapsed:.1f} s, {accepted_mutations} mutations still "
          f"valid and accepted, refusals by kind: {dict(sorted(counts.items()))}")
