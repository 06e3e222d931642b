"""Fuzzing the intent socket: 100k+ random and mutated datagrams through a real socket.

Nothing may crash, nothing accepted may differ from a well-formed message, pure garbage may
never yield an intent, and every refusal is counted by kind. ``make fuzz`` runs the same
harness (``tests/fuzzing.py``) with 10^6 datagrams.
"""

from __future__ import annotations

from pathlib import Path

from tests.fuzzing import fuzz_intent_socket

SEED = 20240611


def test_fuzz_intent_socket(tmp_path: Path) -> None:
    rep = fuzz_intent_socket(tmp_path / "intent.sock", n_random_bytes=40_000,
                             n_random_json=20_000, n_mutated=45_000, seed=SEED)
    assert rep.sent >= 100_000
    assert rep.still_works
    assert rep.accepted_from_garbage == 0
    assert rep.accepted_not_well_formed == 0 and rep.motions_caused == 0
    assert rep.accepted_total + rep.refused_total == rep.sent, "every datagram accepted or counted"
    assert rep.accepted_total == rep.accepted_mutations
    assert rep.accepted_mutations > 100, "the fuzz must also exercise the success path"
    for kind in ("oversize", "empty", "not_utf8", "not_json", "not_object", "duplicate_key",
                 "unknown_field", "missing_field", "bad_version", "bad_field_type",
                 "unknown_intent", "replayed"):
        assert rep.refusals.get(kind, 0) > 0, (kind, rep.refusals)
    print(f"\nfuzz: {rep.sent} datagrams in {rep.elapsed_s:.1f} s, {rep.accepted_mutations} "
          f"mutations still valid and accepted, refusals by kind: {rep.refusals}")
