"""Detects a step change of the background noise level (quiet room -> fan, fume hood).

RNNoise learns the noise as it goes; right after a change it is still tuned to the old room.
This tracker follows the background level (frame energy in dB, speech frames excluded by
RNNoise's probability) on two time scales; when the fast one moves ``threshold_db`` away from
the slow one, the environment changed and the caller may restart the denoiser.
"""

from __future__ import annotations

import math

import numpy as np

from appliance.speech.capture import FRAME_DURATION_S


class NoiseChangeDetector:
    def __init__(self, threshold_db: float = 10.0, *, fast_s: float = 0.15, slow_s: float = 2.0,
                 speech_prob_max: float = 0.3, holdoff_s: float = 1.0) -> None:
        self.threshold_db = threshold_db
        self._a_fast = 1.0 - math.exp(-FRAME_DURATION_S / fast_s)
        self._a_slow = 1.0 - math.exp(-FRAME_DURATION_S / slow_s)
        self.speech_prob_max = speech_prob_max
        self._holdoff = round(holdoff_s / FRAME_DURATION_S)
        self.fast_db: float | None = None
        self.slow_db: float | None = None
        self._since = self._holdoff
        self.changes = 0

    def update(self, samples: np.ndarray, speech_prob: float) -> bool:
        """Feed one frame; True once when a level change is detected."""
        self._since += 1
        energy = float(np.mean(np.square(samples.astype(np.float32)))) + 1.0
        level_db = 10.0 * math.log10(energy)
        if self.fast_db is None or self.slow_db is None:
            self.fast_db = self.slow_db = level_db
            return False
        if speech_prob > self.speech_prob_max and level_db > self.fast_db:
            return False  # speech, not background: do not let it move the estimate up
        self.fast_db += self._a_fast * (level_db - self.fast_db)
        self.slow_db += self._a_slow * (level_db - self.slow_db)
        if abs(self.fast_db - self.slow_db) >= self.threshold_db and self._since >= self._holdoff:
            self.slow_db = self.fast_db
            self._since = 0
            self.changes += 1
            return True
        return False
