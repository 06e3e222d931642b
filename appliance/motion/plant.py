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
        q, v = self.angle_deg, self.velocity_deg_s
        moving = ~self.frozen
        # ufuncs rather than np.clip: np.clip's dispatch costs more than the arithmetic here
        for _ in range(n):
            v_des = np.minimum(np.maximum((target - q) * gain, -v_max), v_max)
            v = (v + np.minimum(np.maximum(v_des - v, -dv_max), dv_max)) * moving
            q = q + v * h
        self.angle_deg, self.velocity_deg_s = q, v
