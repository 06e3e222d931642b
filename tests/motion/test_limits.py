from __future__ import annotations

import numpy as np

from appliance.motion.limits import SafetyLimiter


def test_angle_and_rate_clamps_are_counted(cfg) -> None:
    lim = SafetyLimiter(cfg.limits, 0.01, np.zeros(6))
    out = lim.apply(np.array([150.0, -10, 0, 0, 0, 0]))
    assert out[0] == 2.0 and out[1] == 0.0  # rate-limited towards the clamped 100
    assert lim.angle_clamps.tolist() == [1, 1, 0, 0, 0, 0]
    assert lim.rate_clamps.tolist() == [1, 0, 0, 0, 0, 0]
    for _ in range(100):
        out = lim.apply(np.array([150.0, -10, 0, 0, 0, 0]))
    assert out[0] == 100.0
    assert lim.report()["total"] == lim.total_clamps > 0


def test_non_finite_holds_previous(cfg) -> None:
    lim = SafetyLimiter(cfg.limits, 0.01, np.full(6, 1.0))
    out = lim.apply(np.array([np.nan, np.inf, -np.inf, 1, 1, 1]))
    assert np.all(out == 1.0)
    assert lim.non_finite == 1


def test_initial_reference_is_clamped(cfg) -> None:
    lim = SafetyLimiter(cfg.limits, 0.01, np.full(6, 200.0))
    assert np.all(lim.previous_deg <= cfg.limits.max_angle_deg)


def test_in_range_input_passes_unchanged(cfg) -> None:
    lim = SafetyLimiter(cfg.limits, 0.01, np.zeros(6))
    q = np.array([1.0, 1.5, -1.0, 0.5, 0.2, 1.9])
    assert np.array_equal(lim.apply(q), q)
    assert lim.total_clamps == 0
