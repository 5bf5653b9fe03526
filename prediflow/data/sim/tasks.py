"""Pass 2 of a trial: the two-agent scheduler of a disassembly plan.

:class:`Scheduler` lays the steps of a plan (:mod:`prediflow.data.sim.plan`, pass 1) out in time
with one clock per agent and the causal couplings of the study. The person
(:class:`~prediflow.data.sim.person.Person`) and the robot
(:class:`~prediflow.data.sim.robot_agent.RobotAgent`) each move on their own; the scheduler
couples them in the handovers and waits, and :class:`~prediflow.data.sim.shared_zone.SharedZone`
in the robot's picks. One random generator drives all of them, so the order of the calls is the
order of the draws: reordering steps changes the simulated data. The events
(:mod:`prediflow.data.sim.timeline`):

* ``handover_r2h`` (robot-initiated): the robot fetches the screwdriver and starts towards a
  handover pose; the person starts reaching towards that pose a reaction delay (0.3-0.8 s) later.
* ``handover_h2r``: robot-initiated (the robot comes for the part; the person reaches after a
  delay) or human-initiated (the person offers the part; the robot reacts). ``meta['segments']``
  records the initiator of every interaction.
* ``avoid`` (robot-initiated): the robot enters the shared space to pick a released part; the
  person retracts the hands, leans back and sometimes steps back after a delay, and returns a delay
  after the robot has left.
* ``assist`` (robot-initiated): as ``avoid``, but the person holds the case with the non-dominant
  hand while the robot pulls.
* ``wait`` (robot-initiated release): the person waits for the robot (the tool, or the end of a
  placement) and resumes a delay after the robot releases the part over the bin.
* ``manipulate`` (human): unscrewing, unplugging, pressing latches, lifting parts.
* ``idle``: everything else.
"""

from __future__ import annotations

import numpy as np

from prediflow.data.sim.person import Person
from prediflow.data.sim.plan import N_TOOL_POSES, Component, Plan
from prediflow.data.sim.robot_agent import RobotAgent
from prediflow.data.sim.robot_motion import Layout, RobotScript
from prediflow.data.sim.shared_zone import SharedZone
from prediflow.data.sim.skeleton import Subject
from prediflow.data.sim.timeline import Timeline


class Scheduler:
    """Lay a plan out in time for one person and the robot.

    Args:
        subject: the person.
        layout: the workstation.
        plan: pass-1 output.
        robot: the robot script (its targets are ``plan.targets``).
        rng: random generator.

    Attributes:
        person: the person (their motion script is ``person.human``).
        robot: the robot's clock and moves.
        zone: the robot's picks in the shared space.
        timeline: the labelled events and the log of interactions (``timeline.segments``).
    """

    def __init__(
        self,
        subject: Subject,
        layout: Layout,
        plan: Plan,
        robot: RobotScript,
        rng: np.random.Generator,
    ):
        self.sub, self.lay, self.plan, self.rng = subject, layout, plan, rng
        self.timeline = Timeline()
        self.person = Person(subject, layout, self.timeline, rng)
        self.robot = RobotAgent(plan, robot, rng)
        self.zone = SharedZone(self.person, self.robot, self.timeline, rng)
        self.has_tool = False
        self.tool_k = 0

    # --------------------------------------------------------------------------- handovers
    def r2h_tool(self) -> None:
        """The robot fetches the screwdriver and hands it over (robot-initiated)."""
        t = self.robot.fetch_tool()
        self._robot_to_person(
            t,
            self.plan.names[f"tool_{self.tool_k % N_TOOL_POSES}"],
            "handover_r2h",
            initiator="robot",
            dest="home",
        )
        self.tool_k += 1
        self.has_tool = True

    def _robot_to_person(
        self, t_ready: float, hp: int, label: str, initiator: str, dest: str
    ) -> None:
        """Robot-led handover at pose ``hp``; the person reaches once the robot is under way."""
        p = self.person
        speed = self.rng.uniform(0.9, 1.1)
        lead = self.rng.uniform(0.3, 0.6) * self.robot.script.duration(hp, speed) + p.delay()
        ts = max(t_ready, p.th - lead)
        t_react = ts + lead  # a delay after the person sees the robot well under way
        p.wait_until(t_react, "handover")  # nothing to do until the robot comes
        ta = self.robot.script.move(hp, ts, speed)
        tip = self.plan.targets[hp]
        p.look(None, t_react - 0.15, robot=True)
        d_h = float(np.clip(ta - t_react + self.rng.uniform(-0.15, 0.25), 0.5, 1.8))
        t_hand = p.reach(p.dom, tip + p.grasp_offset(), t_react, d_h, look=False)
        self._exchange(max(ta, t_hand), label, initiator, t_react, dest)

    def _exchange(self, t_meet: float, label: str, initiator: str, t0: float, dest: str) -> None:
        """Hand and gripper meet at ``t_meet``: grasp, release and part ways.

        Receiving the tool (r2h), the person pulls it out of the opened gripper and the robot
        leaves after them. Giving a part (h2r), the robot closes the gripper and pulls away, and
        the person lets go and withdraws a reaction (0.2-0.5 s) after feeling the pull.
        """
        p = self.person
        t_rel = t_meet + p.dur(0.45)
        if label == "handover_h2r":
            t_pull = t_rel + self.rng.uniform(0.05, 0.2)
            self.robot.leave(t_pull, dest)
            t_back = t_pull + p.delay(0.2, 0.5)
        else:
            self.robot.leave(t_rel + self.rng.uniform(0.05, 0.2), dest)
            t_back = t_rel + self.rng.uniform(0.0, 0.15)
        self.timeline.label(t0, max(t_rel + 0.45, t_back + 0.2), label, initiator)
        p.th = p.reach(p.dom, p.ready, t_back)

    def h2r(self, hp: int, dest: str) -> None:
        """The person hands a part (or the tool) to the robot."""
        p = self.person
        hold = p.ready + self.lay.mirror((0.02, 0.04, 0.0))
        p.th = p.reach(p.dom, hold, p.th)
        if self.rng.uniform() < self.sub.p_offer:  # human-initiated: offer, the robot reacts
            # The person holds the part out towards the robot's side; the robot picks a pose
            # near it and the person's hand meets the gripper there once they see where it goes.
            tip = self.plan.targets[hp]
            t0 = p.th + p.dur(0.2)
            offer = self.lay.mirror((0.70, 0.24, 0.25)) + self.rng.normal(0, 0.015, 3)
            t_off = p.reach(p.dom, offer, t0)
            p.look(None, t0 + 0.3, robot=True)
            ts = max(self.robot.tr, t0 + p.delay(0.3, 0.6))
            ta = self.robot.move(hp, ts)
            t_react = max(p.notice(ts, ta) + p.delay(), t_off - 0.1)
            d_h = float(np.clip(ta - t_react + self.rng.uniform(-0.1, 0.2), 0.4, 1.4))
            t_hand = p.reach(p.dom, tip + p.grasp_offset(), t_react, d_h, look=False)
            self._exchange(max(ta, t_hand), "handover_h2r", "human", t0, dest)
        else:  # robot-initiated: it comes once it sees the part is free
            t_ready = max(self.robot.tr, p.th + self.rng.uniform(0.2, 1.0))
            self._robot_to_person(t_ready, hp, "handover_h2r", "robot", dest)

    # -------------------------------------------------------------------------------- run
    def run(self, t_end: float) -> None:
        """Schedule the whole plan (or as much of it as fits before ``t_end``)."""
        p = self.person
        p.idle(self.rng.uniform(1.0, 2.5))
        comps = self.plan.components
        # Per component: return the tool, wait for a placement, shift the stance, pause.
        draws = self.rng.uniform(size=(len(comps) + 1, 4))
        draws[:, 1] = draws[:, 1] < self.sub.p_wait

        def needs_tool(c: Component) -> bool:
            return any(op == "screw" for op, _ in c.ops)

        def preamble(k: int) -> bool:
            """Whether component ``k`` starts with a tool exchange or a wait."""
            c = comps[k]
            return (
                (needs_tool(c) and not self.has_tool)
                or (not needs_tool(c) and self.has_tool and draws[k, 0] < 0.5)
                or bool(draws[k, 1])
            )

        for k, comp in enumerate(comps):
            if p.th > t_end:
                break
            if needs_tool(comp) and not self.has_tool:
                self.zone.flush()
                self.r2h_tool()
            elif not needs_tool(comp) and self.has_tool and draws[k, 0] < 0.5:
                self.zone.flush()
                hp = self.plan.names[f"tool_{self.tool_k % N_TOOL_POSES}"]
                self.tool_k += 1
                self.h2r(hp, "rack")
                self.has_tool = False
            if draws[k, 1]:
                self.zone.flush()
                p.wait_robot(self.robot.t_drop, "placement")
            p.work(comp, self.zone)
            shift, pause = draws[k, 2] < 0.2, draws[k, 3] < 0.15
            if comp.removal == "h2r":
                self.h2r(comp.handover, "bin")
            elif comp.removal.startswith("pick"):
                # The person goes on with the next part while the robot picks this one.
                parallel = (
                    comp.removal == "pick_avoid"
                    and k + 1 < len(comps)
                    and not (shift or pause or preamble(k + 1))
                    and self.rng.uniform() < 0.85
                )
                self.zone.pick(comp, comp.removal == "pick_assist", parallel)
            else:
                p.aside(comp)
            p.human.meta.setdefault("done", []).append(comp.name)
            if shift:
                p.shift_stance()
            if pause:
                p.idle(self.rng.uniform(0.5, 2.0))
        self.zone.flush()
        p.idle(1.0)
