from __future__ import annotations

import numpy as np
import pytest

from appliance.motion.config import MotionConfig, load_motion_config
from appliance.motion.controller import MotionController, Tick
from appliance.motion.plant import PlantModel


@pytest.fixture(scope="session")
def cfg() -> MotionConfig:
    return load_motion_config()


class Rig:
    """Controller + plant, stepped together as the simulator and the motion process do."""

    def __init__(self, cfg: MotionConfig, start: np.ndarray | None = None) -> None:
        self.ctl = MotionController(cfg, start)
        self.plant = PlantModel(cfg.plant, self.ctl.limiter.previous_deg)
        self.ticks: list[Tick] = []
        self.measured: list[np.ndarray] = []  # what the controller saw, per tick

    def run(self, seconds: float) -> list[Tick]:
        out = []
        for _ in range(round(seconds / self.ctl.dt_s)):
            self.measured.append(self.plant.angle_deg.copy())
            tick = self.ctl.step(self.plant.angle_deg, self.plant.velocity_deg_s)
            self.plant.step(tick.q_cmd_deg, self.ctl.dt_s)
            out.append(tick)
        self.ticks += out
        return out

    def run_until(self, state: str, timeout_s: float = 20.0) -> None:
        for _ in range(int(timeout_s / self.ctl.dt_s)):
            if self.ctl.state == state:
                return
            self.run(self.ctl.dt_s)
        raise AssertionError(f"never reached {state}; in {self.ctl.state}")


@pytest.fixture
def rig(cfg: MotionConfig) -> Rig:
    return Rig(cfg)
