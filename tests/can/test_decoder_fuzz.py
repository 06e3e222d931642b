"""Fuzz of the feedback decoder: >= 100k random and mutated frames on the feedback IDs.

Garbage must never crash the decoder, never yield a ``Feedback``, and every frame that is
not used must be counted. The oracle is independent of the decoder: a mutated burst is
only allowed to produce a ``Feedback`` if every one of its frames still satisfies the
reference layout and ranges as re-checked there (``tests/fuzzing.py``, which ``make fuzz``
runs with 10^6 frames).
"""

from __future__ import annotations

from appliance.can import h3_protocol as p
from tests.fuzzing import fuzz_feedback_decoder, fuzz_host_command_decoder


def test_random_and_mutated_feedback_frames() -> None:
    rep = fuzz_feedback_decoder(120_000, seed=20261212)
    assert rep.sent >= 100_000
    # Every burst the oracle calls clean became a Feedback, and nothing else did.
    assert rep.feedback_from_invalid == 0
    assert rep.produced == rep.clean_bursts
    assert rep.produced > 1000, "the fuzz must also exercise the success path"
    assert rep.unused > 10_000
    assert rep.counter.total == rep.unused
    for kind in (p.RejectKind.WRONG_DLC, p.RejectKind.ANGLE_OUT_OF_RANGE,
                 p.RejectKind.VELOCITY_OUT_OF_RANGE, p.RejectKind.TORQUE_OUT_OF_RANGE,
                 p.RejectKind.BURST_TAINTED, p.RejectKind.BURST_DUPLICATE,
                 p.RejectKind.BURST_INCOMPLETE, p.RejectKind.NOT_CLASSIC_DATA_FRAME,
                 p.RejectKind.RUN_TIME_OUT_OF_RANGE):
        assert rep.counter.counts.get(kind, 0) > 0, kind


def test_host_command_decoder_on_random_frames() -> None:
    """The simulator decodes host frames as untrusted too: never raises, and a decoded
    command only ever carries values the reference allows."""
    rep = fuzz_host_command_decoder(30_000, seed=71)
    assert rep.bad_decoded == 0
    assert rep.decoded > 1000 and rep.counter.total == 30_000 - rep.decoded
    assert rep.counter.counts[p.RejectKind.BAD_VALUE] > 0
    assert rep.counter.counts[p.RejectKind.WRONG_DLC] > 0


def test_the_host_command_oracle_catches_a_decoder_that_lets_bad_values_through(
    monkeypatch,
) -> None:
    """The "motions caused" count is not a check that cannot fail: a decoder that passes a
    frame it should refuse for a bad value on as a control-type command is caught."""
    real = p.decode_host_command

    def lax(m):  # type: ignore[no-untyped-def]
        r = real(m)
        if isinstance(r, p.Rejection) and r.kind is p.RejectKind.BAD_VALUE:
            return p.ControlTypeCommand(tuple(bytes(m.data)))  # type: ignore[arg-type]
        return r

    monkeypatch.setattr(p, "decode_host_command", lax)
    assert fuzz_host_command_decoder(5_000, seed=71).motions_caused > 0
