"""The simulated person: a 24-joint skeleton and the body size and habits of each subject.

Segment lengths are fractions of body height from Winter, "Biomechanics and Motor Control of Human
Movement" (4th ed., 2009, Fig. 4.1 anthropometric proportions), with a few percent of individual
variation per bone (left and right equal).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from prediflow.data.trial import Skeleton

JOINT_NAMES = (
    "pelvis", "spine", "chest", "neck", "head", "head_top",
    "l_clavicle", "l_shoulder", "l_elbow", "l_wrist", "l_hand",
    "r_clavicle", "r_shoulder", "r_elbow", "r_wrist", "r_hand",
    "l_hip", "l_knee", "l_ankle", "l_foot",
    "r_hip", "r_knee", "r_ankle", "r_foot",
)  # fmt: skip
PARENTS = (
    -1, 0, 1, 2, 3, 4,
    2, 6, 7, 8, 9,
    2, 11, 12, 13, 14,
    0, 16, 17, 18,
    0, 20, 21, 22,
)  # fmt: skip
JOINT = {name: i for i, name in enumerate(JOINT_NAMES)}


def hrc_skeleton() -> Skeleton:
    """The ``hrc_sim`` skeleton (J = 24)."""
    return Skeleton("hrc_sim_24", JOINT_NAMES, PARENTS)


@dataclass(frozen=True)
class Subject:
    """Body size (metres) and behavioural habits of one simulated person.

    Attributes:
        sid: subject id, e.g. ``"S3"``.
        height: standing height.
        handed: +1 right-handed, -1 left-handed (the workstation is mirrored for left-handers).
        speed: multiplier of all human durations (> 1 is slower).
        delay: mean reaction delay to robot motion in seconds.
        stance_x: preferred pelvis distance from the robot base along +x.
        stance_w: distance between the ankles.
        lean_pref: extra forward lean in radians.
        swivel: elbow swivel away from the body in radians.
        curvature: sideways bulge of reaching paths as a fraction of their length.
        p_assist: probability of holding the case (instead of stepping back) when the robot pulls.
        p_wait: probability of waiting for the robot to finish a placement before the next step.
        p_offer: probability that the person, not the robot, starts a human-to-robot handover.
        fidget: amplitude of idle sway in metres.
        avoid_gain: how far (radians) the trunk leans away from a robot tool tip at the chest.
        bones: segment lengths, see :func:`sample_subjects`.
    """

    sid: str
    height: float
    handed: int
    speed: float
    delay: float
    stance_x: float
    stance_w: float
    lean_pref: float
    swivel: float
    curvature: float
    p_assist: float
    p_wait: float
    p_offer: float
    fidget: float
    bones: dict
    avoid_gain: float = 0.15

    def to_dict(self) -> dict:
        """JSON-ready form (for ``Trial.meta``)."""
        d = asdict(self)
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


# Fractions of height H (Winter 2009): hip joint at 0.53 H above the floor, shoulder at 0.818 H,
# top of head at H; upper arm 0.186 H, forearm 0.146 H, thigh 0.245 H, shank 0.246 H.
_BONE_FRACTIONS = {
    "pelvis_hip_w": 0.050,  # half distance between the hip joint centres
    "pelvis_hip_h": 0.030,  # pelvis (sacrum) joint above the hip joint centres
    "spine": 0.105,
    "chest": 0.115,
    "neck": 0.070,
    "head": 0.060,
    "head_top": 0.075,
    "clavicle_w": 0.022,
    "clavicle_h": 0.045,
    "shoulder_w": 0.095,
    "upper_arm": 0.186,
    "forearm": 0.146,
    "hand": 0.050,  # wrist to the centre of the grasp
    "thigh": 0.245,
    "shank": 0.246,
    "ankle_h": 0.039,
    "foot": 0.110,  # ankle to the ball of the foot
}


def sample_subjects(n: int, rng: np.random.Generator) -> list[Subject]:
    """Draw ``n`` people; every fourth one (index 2, 6, ...) is left-handed.

    Args:
        n: number of subjects.
        rng: random generator (the only source of randomness).

    Returns:
        ``n`` subjects with ids ``S1 .. Sn``.
    """
    spread = np.linspace(1.60, 1.90, n) if n > 1 else np.full(1, 1.75)
    heights = rng.permutation(spread) + rng.normal(0, 0.01, n)
    subjects = []
    for i in range(n):
        h = float(heights[i])
        bones = {k: float(f * h * (1 + rng.normal(0, 0.03))) for k, f in _BONE_FRACTIONS.items()}
        subjects.append(
            Subject(
                sid=f"S{i + 1}",
                height=h,
                handed=-1 if i % 4 == 2 else 1,
                speed=float(rng.uniform(0.8, 1.25)),
                delay=float(rng.uniform(0.35, 0.6)),
                stance_x=float(rng.uniform(0.93, 1.03)),
                stance_w=float(rng.uniform(0.22, 0.34)),
                lean_pref=float(rng.uniform(0.0, 0.12)),
                swivel=float(rng.uniform(0.25, 0.7)),
                curvature=float(rng.uniform(0.03, 0.12)),
                p_assist=float(rng.uniform(0.35, 0.8)),
                p_wait=float(rng.uniform(0.3, 0.7)),
                p_offer=float(rng.uniform(0.15, 0.45)),
                fidget=float(rng.uniform(0.004, 0.012)),
                bones=bones,
                avoid_gain=float(rng.uniform(0.15, 0.3)),
            )
        )
    return subjects
