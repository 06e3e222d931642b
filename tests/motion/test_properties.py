"""Property-based: random intent sequences at random times never break the safety rules."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from appliance.motion.fsm import INTENTS, TRANSITIONS
from tests.motion.conftest import Rig

ALLOWED_EDGES = set()
for tr in TRANSITIONS:
    sources = tr["source"] if isinstance(tr["source"], list) else [tr["source"]]
    for s in sources:
        if tr["dest"] is not None:
            ALLOWED_EDGES.add((s, tr["dest"]) if s != "*" else ("*", tr["dest"]))

events = st.lists(
    st.tuples(st.floats(min_value=0.0, max_value=4.0), st.sampled_from([*INTENTS, "reset",
                                                                          "fault"])),
    min_size=1, max_size=25,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(script=events, start=st.sampled_from(["sit", "stand", "mid"]))
# found by Hypothesis: two "speed up"s during the initiation ramp overshot the amplitude limit
@example(script=[(2.0, "walk"), (0.0, "speed_up"), (0.0, "speed_up"), (1.0, "stop")],
         start="stand")
def test_random_sessions_are_safe(cfg, script, start) -> None:
    start_q = {"sit": None, "stand": np.zeros(6),
               "mid": np.array([40.0, 45, 3, 40, 45, 3])}[start]
    rig = Rig(cfg, start_q)
    lim = cfg.limits
    max_step = np.minimum(lim.max_velocity_deg_s * cfg.control_period_s, lim.max_step_deg)
    prev_cmd = rig.ctl.limiter.previous_deg.copy()
    prev_state = rig.ctl.state
    for gap_s, intent in script:
        if intent == "reset":
            rig.ctl.reset()
        elif intent == "fault":
            rig.ctl.fault("injected")
        else:
            result = rig.ctl.handle_intent(intent)
            assert result.accepted or result.reason
        first = len(rig.ticks)
        for k, tick in enumerate(rig.run(max(gap_s, 0.01))):
            measured = rig.measured[first + k]
            q = tick.q_cmd_deg
            assert np.all(np.isfinite(q)) and np.all(np.isfinite(tick.q_des_deg))
            assert np.all(q >= lim.min_angle_deg - 1e-9) and np.all(q <= lim.max_angle_deg + 1e-9)
            if not tick.hold:
                # position commands move at most one step per tick; while holding, the H3
                # holds its measured angles and the command follows them (so the first
                # position command after a hold starts from the measured angles)
                assert np.all(np.abs(q - prev_cmd) <= max_step + 1e-9)
            else:
                assert np.allclose(q, np.clip(measured, lim.min_angle_deg, lim.max_angle_deg))
            if tick.state in ("initiation", "walk", "completion"):
                d = tick.theta[3] - tick.theta[0] - math.pi
                assert abs(math.atan2(math.sin(d), math.cos(d))) < 1e-6
                assert 0 < tick.omega <= cfg.cpg.omega_max_rad_s + 1e-9
                assert cfg.cpg.amplitude_min - 1e-9 <= tick.r <= cfg.cpg.amplitude_max + 1e-9
            if tick.state != prev_state:
                assert ((prev_state, tick.state) in ALLOWED_EDGES
                        or tick.state == "held"), (prev_state, tick.state)
            prev_state = tick.state
            prev_cmd = q
