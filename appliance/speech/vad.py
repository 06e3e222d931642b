"""Speech score for the endpointer: RNNoise's speech probability, gated by the frame's level
above a fast-adapting noise floor.

RNNoise answers "is there speech?", not "is the wearer speaking?": in babble (a cafeteria, a
ward) its probability stays high all the time, an utterance never ends, and every command is
cut at the length limit (IER 96-100 % in babble measured without this gate). The wearer's
headset microphone is close to the mouth, so the wearer is louder than the background. The
floor is a minimum-statistics estimate: the minimum of the 100 ms-smoothed frame level over
the last ``window_s``. It follows a drop at once and a rise (quiet room -> fan) within
``window_s``, which is faster than the denoiser's own adaptation. Frames less than
``margin_db`` above the floor score zero, ``margin_db + ramp_db`` and more keep the full
probability.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from appliance.speech.capture import FRAME_DURATION_S


def frame_level_db(samples: np.ndarray) -> float:
    """Power of one frame in dB re 1 LSB^2, DC removed (a DC offset is not sound)."""
    x = samples.astype(np.float32)
    x = x - float(x.mean())
    return 10.0 * math.log10(float(np.mean(x * x)) + 1.0)


class NoiseFloorGate:
    def __init__(self, window_s: float = 1.0, margin_db: float = 3.0, ramp_db: float = 4.0,
                 smooth_s: float = 0.1) -> None:
        self.enabled = margin_db > 0
        self.margin_db = margin_db
        self.ramp_db = ramp_db
        self._alpha = 1.0 - math.exp(-FRAME_DURATION_S / smooth_s)
        self._fast_alpha = 1.0 - math.exp(-FRAME_DURATION_S / 0.03)
        self._window = max(2, round(window_s / FRAME_DURATION_S))
        self.reset()

    def reset(self) -> None:
        self._smooth_db: float | None = None
        self._fast_db: float | None = None
        # Monotonic deque of (index, level): the window minimum in O(1) per frame.
        self._mins: deque[tuple[int, float]] = deque()
        self._i = 0
        self.floor_db = 0.0

    def score(self, samples: np.ndarray, speech_prob: float, track_floor: bool = True
              ) -> float:
        """``track_floor=False`` inside an utterance: the floor is the background's, and a
        command longer than the window would otherwise become its own floor (the minimum of
        the last second of speech) and close the gate on its own words."""
        level_db = frame_level_db(samples)
        if self._smooth_db is None or self._fast_db is None:
            self._smooth_db = self._fast_db = level_db
        self._smooth_db += self._alpha * (level_db - self._smooth_db)
        self._fast_db += self._fast_alpha * (level_db - self._fast_db)
        if track_floor or not self._mins:
            self._i += 1
            while self._mins and self._mins[-1][1] >= self._smooth_db:
                self._mins.pop()
            self._mins.append((self._i, self._smooth_db))
            while self._mins[0][0] <= self._i - self._window:
                self._mins.popleft()
            self.floor_db = self._mins[0][1]
        if not self.enabled:
            return speech_prob
        above = self._fast_db - self.floor_db - self.margin_db
        gate = min(1.0, max(0.0, above / self.ramp_db))
        return speech_prob * gate
