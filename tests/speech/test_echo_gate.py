"""The echo gate alone (pure arithmetic on levels): it learns the leak from frames that look
like the prompt, not from the wearer's, and passes the wearer over a prompt."""

from __future__ import annotations

from appliance.speech.echo_gate import INITIAL_LEAK_DB, EchoGate


def test_learns_the_leak_and_gates_the_prompt_but_not_the_wearer() -> None:
    gate = EchoGate()
    assert gate.leak_db == INITIAL_LEAK_DB
    for i in range(60):  # the prompt plays at 70 dB, the microphone hears it 20 dB down
        ref = 70.0 - (i % 5)  # the loudest recent block; the frame itself varies below it
        assert gate.factor(ref - 20.0 - (i % 3), ref, in_utterance=False, floor_db=10.0) == 0
    assert -21.0 <= gate.leak_db <= -19.0
    # the wearer, 25 dB above the prompt's leak: heard
    assert gate.factor(75.0, 70.0, in_utterance=False, floor_db=10.0) == 1.0


def test_the_wearers_first_frames_do_not_teach_the_leak() -> None:
    gate = EchoGate()
    for _ in range(30):
        gate.factor(50.0, 70.0, in_utterance=False, floor_db=10.0)
    before = gate.leak_db
    for _ in range(5):  # the wearer starts, before the endpointer has opened
        assert gate.factor(72.0, 70.0, in_utterance=False, floor_db=10.0) == 1.0
    assert gate.leak_db == before


def test_pauses_of_the_prompt_over_a_loud_room_teach_nothing() -> None:
    gate = EchoGate()
    for _ in range(50):  # the microphone hears the room (45 dB), not the quiet prompt
        assert gate.factor(45.0, 60.0, in_utterance=False, floor_db=44.0) == 0.0
    assert gate.leak_db == INITIAL_LEAK_DB  # -15 dB would have been learnt: the room's


def test_no_reference_means_no_gate() -> None:
    gate = EchoGate()
    assert gate.factor(30.0, 0.0, in_utterance=False) == 1.0
    assert gate.factor(30.0, 19.0, in_utterance=True) == 1.0
