import numpy as np

from appliance.speech.endpoint import EndpointConfig, Endpointer, EndpointEvent

CFG = EndpointConfig(start_threshold=0.6, end_threshold=0.35, start_frames=3, preroll_s=0.05,
                     hangover_complete_s=0.1, hangover_incomplete_s=0.5, max_utterance_s=2.0,
                     min_speech_s=0.1)


def run(scores, complete=False, cfg=CFG):
    ep = Endpointer(cfg, lambda: complete)
    frame = np.zeros(160, np.int16)
    out = []
    for i, s in enumerate(scores):
        for o in ep.push(frame, s):
            out.append((i, o))
    for o in ep.flush():
        out.append((len(scores), o))
    return [(i, o.event, o.reason, o.speech_end_frame, len(o.frames)) for i, o in out
            if o.event is not EndpointEvent.AUDIO]


def test_onset_needs_consecutive_frames_and_gets_preroll():
    events = run([0.0] * 10 + [0.9, 0.1, 0.9, 0.9, 0.9] + [0.9] * 20 + [0.0] * 60)
    start = events[0]
    assert start[1] is EndpointEvent.START and start[0] == 14
    assert start[4] == 5  # 50 ms of preroll incl. the onset frames
    end = events[1]
    assert end[1] is EndpointEvent.END and end[3] == 34


def test_hangover_is_short_after_a_complete_command_and_long_otherwise():
    scores = [0.9] * 30 + [0.0] * 80
    assert run(scores, complete=True)[1][0] == 30 + 10 - 1
    assert run(scores, complete=False)[1][0] == 30 + 50 - 1


def test_command_completed_a_few_frames_into_the_pause_gets_the_short_hangover():
    """The decoder commits the last word only after some silence: the partial becomes a
    complete command a few frames into the pause, and that must still end the utterance
    after the short hangover rather than the long one."""
    ep_frames = []

    def complete_after_pause_frames(n):
        def is_complete():
            return len(ep_frames) >= 30 + n
        return is_complete

    scores = [0.9] * 30 + [0.0] * 80
    ep = Endpointer(CFG, complete_after_pause_frames(4))
    frame = np.zeros(160, np.int16)
    ends = []
    for i, score in enumerate(scores):
        ep_frames.append(i)
        ends += [i for o in ep.push(frame, score) if o.event is EndpointEvent.END]
    assert ends == [30 + 10 - 1]


def test_pause_shorter_than_hangover_does_not_split():
    scores = [0.9] * 30 + [0.0] * 30 + [0.9] * 30 + [0.0] * 60
    events = run(scores)
    assert [e[1] for e in events] == [EndpointEvent.START, EndpointEvent.END]


def test_max_length_ends_endless_speech():
    events = run([0.9] * 500)
    ends = [e for e in events if e[1] is EndpointEvent.END]
    assert ends and ends[0][2] == "max_length"
    assert ends[0][0] - events[0][0] < 200


def test_short_burst_is_discarded():
    events = run([0.0] * 5 + [0.9] * 3 + [0.0] * 80)
    assert [e[1] for e in events] == [EndpointEvent.START, EndpointEvent.DISCARD]


def test_stream_ending_mid_utterance_is_flushed():
    events = run([0.9] * 40)
    assert events[-1][1] is EndpointEvent.END and events[-1][2] == "end_of_stream"


def test_level_gate_scores_steady_background_as_no_speech():
    from appliance.speech.vad import NoiseFloorGate

    rng = np.random.default_rng(1)
    gate = NoiseFloorGate(window_s=1.0, margin_db=3.0)
    background = [gate.score((rng.normal(0, 300, 160)).astype(np.int16), 0.9)
                  for _ in range(200)]
    assert max(background[120:]) < 0.5  # babble-like "speech" at the floor level is gated
    loud = [gate.score((rng.normal(0, 3000, 160)).astype(np.int16), 0.9) for _ in range(20)]
    assert loud[-1] > 0.85  # the wearer, 20 dB above the floor, keeps the probability


def test_level_gate_ignores_dc_offset():
    from appliance.speech.vad import NoiseFloorGate

    gate = NoiseFloorGate()
    scores = [gate.score(np.full(160, 10000 if i > 100 else 0, np.int16), 1.0)
              for i in range(200)]
    assert max(scores[101:]) == 0.0
