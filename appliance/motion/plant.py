"""Plant model: six position-controlled joint actuators, for simulation.

Each joint follows its position command like a stiff servo: commanded velocity is the position
error over a time constant, bounded by a velocity limit, and the change of velocity is bounded
by an acceleration limit. This is deliberately simple, but it gives what the planner's closed
loop must cope with on a real exoskeleton: measured angles that lag the commands, and motions
that take time to settle. The CAN-level Exo-H3 simulator uses the same model.
"""

from __future__ import annotations

import numpy as np

from appliance.motion.config import PlantConfig
from appliance.motion.joints import N_JOINTS

# integrate at 200 Hz: h = tau/10 keeps explicit Euler accurate and stable for the 100 Hz caller
_SUBSTEP_S = 0.005


class PlantModel:
    def __init__(self, config: PlantConfig, initial_angle_deg: np.ndarray) -> None:
        self.config = config
        self.angle_deg = np.array(initial_angle_deg, dtype=float).reshape(N_JOINTS)
        self.velocity_deg_s = np.zeros(N_JOINTS)
        #: joints that do not move (fault injection: a frozen joint); a bool mask
        self.frozen = np.zeros(N_JOINTS, dtype=bool)

    def step(self, q_cmd_deg: np.ndarray, dt_s: float) -> None:
        """Advance ``dt_s`` seconds towards the position command ``q_cmd_deg``."""
        cfg = self.config
        n = max(1, round(dt_s / _SUBSTEP_S))
        h = dt_s / n
        target = np.asarray(q_cmd_deg, dtype=float)
        dv_max = cfg.max_acceleration_deg_s2 * h
        v_max = cfg.max_velocity_deg_s
        gain = 1.0 / cfg.time_constant_s
        # Plain floats over six joints: numpy's per-call overhead on 6-element arrays was most
        # of this function's time, and simulate spends a fifth of each tick here. The
        # arithmetic and its order are the same as the array form (clamp, then integrate).
        q = self.angle_deg.tolist()
        v = self.velocity_deg_s.tolist()
        goal = target.tolist()
        joints = [j for j, frozen in enumerate(self.frozen.tolist()) if not frozen]
        for j in range(N_JOINTS):
            if j not in joints:
                v[j] = 0.0
        for _ in range(n):
            for j in joints:
                v_des = min(max((goal[j] - q[j]) * gain, -v_max), v_max)
                vj = v[j] + min(max(v_des - v[j], -dv_max), dv_max)
                v[j] = vj
                q[j] = q[j] + vj * h
        self.angle_deg, self.velocity_deg_s = np.array(q), np.array(v)
