"""Barge-in over the appliance's own prompts: while a prompt plays, a microphone frame counts
as the wearer only if it is clearly louder than the prompt would be at the microphone, and a
frame that does not is attenuated by 30 dB before the recogniser hears it (echo suppression,
as a speakerphone does it: the pipeline's gain per frame, from ``factor``).

Without this, the prompt's leak from the earpiece into the headset microphone opens an
utterance before the wearer speaks; the wearer's "robot, stop" then lands in the middle of an
utterance whose start is the prompt, and was not recognised (measured: "robot stop" over a
prompt leaking at -20 dB was heard as "what"). With it, the utterance opens when the wearer
does, and the prompt underneath is 20 dB or more below the wearer's voice.

The leak (microphone level minus the level the player handed out) is learnt while a prompt
plays and nobody speaks: the 90th percentile of the recent observations, starting from a
cautious -10 dB. A full acoustic echo canceller would remove the leak rather than gate on it; a
headset's leak is small and steady, and this costs a comparison per frame.
"""

from __future__ import annotations

import statistics
from collections import deque

INITIAL_LEAK_DB = -10.0
MARGIN_DB = 6.0
RAMP_DB = 4.0
OBSERVATIONS = 50  # 0.5 s of frames with the prompt and no wearer
#: Reference levels below this (dB re 1 LSB^2, about -70 dBFS) are silence, not a prompt.
MIN_REFERENCE_DB = 20.0
#: The leak is learnt from frames whose output is this far above the room's level.
OBSERVE_ABOVE_FLOOR_DB = 30.0
#: Frames judged to be the prompt are heard this much quieter by the recogniser (-30 dB).
SUPPRESSED_GAIN = 10.0 ** (-30.0 / 20.0)


class EchoGate:
    def __init__(self, initial_leak_db: float = INITIAL_LEAK_DB) -> None:
        self._initial = initial_leak_db
        self._obs: deque[float] = deque(maxlen=OBSERVATIONS)
        self.leak_db = initial_leak_db

    def reset(self) -> None:
        self._obs.clear()
        self.leak_db = self._initial

    def factor(self, mic_db: float, reference_db: float, in_utterance: bool,
               floor_db: float = 0.0) -> float:
        """1: the frame may be the wearer; 0: it is the prompt's own sound (ramped).

        ``floor_db``: the room's level at the microphone. The leak is learnt only from frames
        whose output is well above it (in the prompt's pauses the microphone measures the
        room, not the leak) and that do not already look like the wearer."""
        if reference_db < MIN_REFERENCE_DB:
            return 1.0
        above = mic_db - (reference_db + self.leak_db) - MARGIN_DB
        if (not in_utterance and above <= 0.0
                and reference_db >= floor_db + OBSERVE_ABOVE_FLOOR_DB):
            # Only frames that look like the prompt teach the leak: the wearer's first
            # frames, before the endpointer opens, would otherwise teach it that the prompt
            # is as loud as the wearer (measured: +5 dB within 30 ms, and the command lost).
            self._obs.append(min(6.0, max(-60.0, mic_db - reference_db)))
            if len(self._obs) >= 10:
                # A high quantile: the reference is the loudest recent block, so most frames
                # (the prompt's softer parts, its pauses) sit below the true leak; its peaks
                # sit at it.
                self.leak_db = statistics.quantiles(self._obs, n=10)[-1]
        return min(1.0, max(0.0, above / RAMP_DB))
