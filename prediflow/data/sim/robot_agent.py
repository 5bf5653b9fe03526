"""The robot's side of the schedule: its clock and the moves it makes on its own."""

from __future__ import annotations

import numpy as np

from prediflow.data.sim.plan import Plan
from prediflow.data.sim.robot_motion import RobotScript


class RobotAgent:
    """The robot's clock and its moves between the plan's task positions.

    Args:
        plan: pass-1 output (its targets are the script's).
        script: the robot's joint-space script.
        rng: the trial's random generator (shared with the person: draws interleave).

    Attributes:
        tr: the robot's clock: free from this time on.
        t_drop: when the robot last released a part (or the tool) and starts to leave.
    """

    def __init__(self, plan: Plan, script: RobotScript, rng: np.random.Generator):
        self.plan, self.script, self.rng = plan, script, rng
        self.tr = 0.0
        self.t_drop = 0.0

    def move(self, name_or_idx: str | int, t0: float, speed: float = 1.0) -> float:
        """Robot move to a named or indexed task position; returns the arrival time."""
        idx = self.plan.names[name_or_idx] if isinstance(name_or_idx, str) else name_or_idx
        return self.script.move(idx, t0, speed * self.rng.uniform(0.9, 1.1))

    def fetch_tool(self) -> float:
        """Take the screwdriver from the rack; returns when the gripper has it above the rack."""
        t = self.move("rack_above", self.tr)
        t = self.move("rack", t, 0.6)
        return self.move("rack_above", t + 0.4, 0.6)  # gripper closes on the tool

    def leave(self, t0: float, dest: str) -> None:
        """After a handover: to the bin (part) or the rack (tool), then home."""
        if dest == "bin":
            t = self.move("bin", t0)
            self.t_drop = t + 0.3
            self.tr = self.move("home", self.t_drop)
        elif dest == "rack":
            t = self.move("rack_above", t0)
            t = self.move("rack", t, 0.6)
            t = self.move("rack_above", t + 0.3, 0.6)
            self.t_drop = t
            self.tr = self.move("home", t)
        else:
            self.t_drop = t0
            self.tr = self.move("home", t0)
