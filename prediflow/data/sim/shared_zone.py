"""The shared space: the robot's picks in the case and the person making room for them."""

from __future__ import annotations

import numpy as np

from prediflow.data.sim.person import Person
from prediflow.data.sim.plan import Component
from prediflow.data.sim.robot_agent import RobotAgent
from prediflow.data.sim.timeline import Timeline


class SharedZone:
    """Coordinates a robot pick in the shared space with the person's avoidance or assistance.

    A pick in parallel mode stays *pending* until the person reacts to it: their steps
    (:meth:`~prediflow.data.sim.person.Person.work`) ask :meth:`due` and play the reaction out
    with :meth:`pause` wherever they are.

    Args:
        person: the person.
        robot: the robot.
        timeline: where the interactions are labelled.
        rng: the trial's random generator (shared by both agents: draws interleave).
    """

    def __init__(
        self, person: Person, robot: RobotAgent, timeline: Timeline, rng: np.random.Generator
    ):
        self.person, self.robot, self.timeline, self.rng = person, robot, timeline, rng
        self._pending: dict | None = None  # a robot pick the person has not reacted to yet

    def pending(self) -> bool:
        """Whether a robot pick is on its way that the person has not reacted to yet."""
        return self._pending is not None

    def due(self, t: float) -> bool:
        """Whether a pending robot pick makes the person react before ``t``."""
        return self._pending is not None and self._pending["t_react"] < t

    def reaction_time(self) -> float:
        """When the person reacts to the pending pick."""
        return self._pending["t_react"]

    def flush(self) -> None:
        """Play out a pending robot pick before a step that is not work on a component."""
        if self._pending is not None:
            self.person.th = max(self.person.th, self.pause(None))

    def pause(self, non_goal: np.ndarray | None) -> float:
        """React to the pending robot pick: retract, lean away, maybe step back, come back.

        Returns:
            When the person is back in position (the hands are at rest, about to return).
        """
        p = self.person
        pk, self._pending = self._pending, None
        t_react, t_ret, t_back = pk["t_react"], pk["t_ret"], pk["t_back"]
        p.look(None, t_react, robot=True)
        for k, h in enumerate((p.dom, p.non)):
            away = p.rest_point(h) + [0.03, 0.0, 0.05] + pk["away"]
            p.reach(h, away, t_react + 0.05 * k, t_ret, look=False)
        p.human.lean.move(t_react, p.dur(0.7), -pk["lean"])
        if pk["step"] > 0:
            p.human.step_to(t_react + 0.1, p.center + [pk["step"], 0.0], p.dur(0.8))
        p.human.lean.move(t_back, p.dur(0.6), 0.0)
        if pk["step"] > 0:
            p.human.step_to(t_back, p.center, p.dur(0.8))
        self.timeline.label(t_react, t_back + 0.3, "avoid", "robot")
        if non_goal is not None:
            p.reach(p.non, non_goal, t_back + 0.1)
        return t_back

    def pick(self, comp: Component, assist: bool, parallel: bool = False) -> None:
        """The robot enters the shared space and removes a released part.

        With ``parallel`` (avoid only) the person goes on with the next component and the robot
        comes when it decides to (independently of what the person does); the reaction is then
        played out by the person's work. Otherwise the person stays by the part until they react.
        """
        p, r = self.person, self.robot
        ts = max(r.tr, p.th + self.rng.uniform(*((0.3, 3.0) if parallel else (0.2, 1.6))))
        t_hover = r.move(comp.hover, ts)
        t_react = p.notice(ts, t_hover) + p.delay(0.2, 0.6)
        t_ret = p.dur(0.6)
        t_clear = t_react + t_ret
        t_desc = max(t_hover, t_clear + 0.1)
        t = r.move(comp.grasp, t_desc, 0.4)
        t = r.move(comp.hover, t + 0.4, 0.3 if assist else 0.45)  # pull the part out
        t_bin = r.move("bin", t)
        t_exit = t + 0.35 * (t_bin - t)
        r.t_drop = t_bin + 0.3
        r.tr = r.move("home", r.t_drop)
        t_back = t_exit + p.delay()
        if not assist:
            self._pending = {"t_react": t_react, "t_ret": t_ret, "t_back": t_back}
            self._pending.update(self.avoidance(comp.pos))
            if not parallel:
                near = comp.pos + np.array([0.06, 0.0, 0.09]) + self.rng.normal(0, 0.015, 3)
                p.reach(p.dom, near, p.th)  # hand stays by the released part
                self.timeline.label(p.th, t_react, "manipulate")
                p.th = self.pause(None)
                p.look(p.ready, p.th)
            return
        # Assist: the person stays by the part, then holds the case while the robot pulls.
        near = comp.pos + np.array([0.06, 0.0, 0.09]) + self.rng.normal(0, 0.015, 3)
        p.reach(p.dom, near, p.th)
        self.timeline.label(p.th, t_react, "manipulate")
        p.look(None, t_react, robot=True)
        hold = (
            p.lay.mirror((0.71, -0.16, 0.21))
            if self.rng.uniform() < 0.6
            else p.lay.mirror((0.56, -0.24, 0.21))
        )
        p.reach(p.non, hold, t_react, t_ret, look=False)
        rest = p.rest_point(p.dom) + [0.0, 0.0, 0.1]
        p.reach(p.dom, rest, t_react + 0.05, t_ret, look=False)
        self.timeline.label(t_react, t_back + 0.3, "assist", "robot")
        p.th = t_back
        p.look(p.ready, t_back)

    def avoidance(self, target: np.ndarray) -> dict:
        """How the person makes room for a robot coming to ``target`` (3,) in the case.

        The closer the robot's target is to the person (larger x), the further they lean back
        and the likelier they step back; the hands retract away from the target's side. Which
        part the robot goes for shows in its heading, so its motion predicts the avoidance.

        Returns:
            ``{"lean": rad, "step": m (0: no step), "away": (3,) hand offset}``.
        """
        close = float(np.clip((target[0] - 0.35) / 0.3, 0.0, 1.0))
        lateral = float(np.tanh((target[1] - self.person.center[1]) / 0.1))
        step = self.rng.uniform() < 0.1 + 0.4 * close
        return {
            "lean": self.rng.uniform(0.07, 0.14) + 0.1 * close,
            "step": self.rng.uniform(0.06, 0.1) if step else 0.0,
            "away": np.array([0.04 * close, -0.07 * lateral, 0.0]),
        }
