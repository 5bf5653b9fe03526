"""The simulated study: people, splits and one trial after another (see ``docs/hrc_sim.md``)."""

from __future__ import annotations

import logging
import time

import numpy as np

from prediflow.data.robot import RobotModel
from prediflow.data.sim.human import synthesize_pose
from prediflow.data.sim.plan import plan_disassembly
from prediflow.data.sim.robot_motion import Layout, RobotScript, solve_targets
from prediflow.data.sim.signals import smooth_noise
from prediflow.data.sim.skeleton import Subject, hrc_skeleton, sample_subjects
from prediflow.data.sim.tasks import Scheduler
from prediflow.data.sim.timeline import EVENT_NAMES
from prediflow.data.trial import Trial

log = logging.getLogger(__name__)

SIM_VERSION = "hrc_sim/2"


def assign_subjects(split: tuple[int, int, int], n_subjects: int) -> list[tuple[str, int]]:
    """Give every trial a split and a subject index.

    With at least 4 subjects and at least 2 validation (test) trials, one person is seen only in
    validation and another only in test (half of that split's trials, rounded down); all other
    trials go round-robin over the remaining people, so every split also contains people from
    the training split.

    Returns:
        One ``(split, subject index)`` per trial, train trials first.
    """
    n_train, n_val, n_test = split
    held_val = n_subjects >= 4 and n_val >= 2
    held_test = n_subjects >= 4 and n_test >= 2
    seen = list(range(n_subjects - int(held_val) - int(held_test)))
    out: list[tuple[str, int]] = []
    k = 0  # val and test continue the round-robin, so they meet several training people
    for name, n, held, sid in (
        ("train", n_train, False, -1),
        ("val", n_val, held_val, len(seen)),
        ("test", n_test, held_test, n_subjects - 1),
    ):
        n_held = n // 2 if held else 0
        for _ in range(n - n_held):
            out.append((name, seen[k % len(seen)]))
            k += 1
        if name == "train":
            k = 0
        out.extend((name, sid) for _ in range(n_held))
    return out


def simulate_trial(
    index: int,
    subject: Subject,
    split: str,
    seed: int,
    trial_seconds: float,
    fps: float,
    noise_std: float,
    robot: RobotModel,
) -> Trial:
    """Simulate one disassembly trial (a pure function of ``seed`` and ``index``).

    Args:
        index: trial number (also seeds the trial's random stream).
        subject: who performs it.
        split: ``train``, ``val`` or ``test``.
        seed: study seed.
        trial_seconds: nominal length; the trial lasts 0.95-1.05 times this.
        fps: frame rate.
        noise_std: RMS 3D tracking noise per joint in metres (correlated over ~2 frames).
        robot: the robot model.

    Returns:
        The trial.
    """
    rng = np.random.default_rng([seed, index])
    layout = Layout(side=subject.handed)
    duration = trial_seconds * rng.uniform(0.95, 1.05)
    n_frames = int(round(duration * fps))
    plan = plan_disassembly(rng, layout, subject)
    tips = np.stack(plan.targets)  # (N, 3)
    q_targets = solve_targets(robot, tips, layout.robot_seed())  # (N, Q)
    script = RobotScript(q_targets, tips, robot.v_max, start=plan.names["home"])
    sched = Scheduler(subject, layout, plan, script, rng)
    sched.run(duration)

    q = script.render(n_frames, fps)  # (T, Q)
    q = np.clip(q, robot.q_low, robot.q_high)
    keypoints = robot.forward(q)  # (T, K, 3), one batched FK call
    human = synthesize_pose(subject, sched.person.human, keypoints[:, -1], n_frames, fps, rng)
    if noise_std > 0:
        J = human.shape[1]
        noise = smooth_noise(n_frames, J * 3, 2.0, noise_std / np.sqrt(3.0), rng)
        human = human + noise.reshape(n_frames, J, 3)
    segments = [
        {
            **s,
            "start": int(np.ceil(s["t0"] * fps)),
            "end": min(int(np.ceil(s["t1"] * fps)), n_frames),
        }
        for s in sched.timeline.segments
        if s["t0"] * fps < n_frames
    ]
    meta = {
        "sim": SIM_VERSION,
        "seed": int(seed),
        "index": int(index),
        "handed": "right" if subject.handed > 0 else "left",
        "subject_params": subject.to_dict(),
        "components_done": list(sched.person.human.meta.get("done", [])),
        "sequence": [c.name for c in plan.components],
        "segments": segments,
        "initiator_rule": "handover_r2h, avoid, assist, wait: robot; handover_h2r: see segments",
    }
    return Trial(
        human=human.astype(np.float32),
        fps=float(fps),
        skeleton=hrc_skeleton(),
        trial_id=f"hrc_sim_{index:03d}",
        subject=subject.sid,
        split=split,
        robot_q=q.astype(np.float32),
        robot=keypoints.astype(np.float32),
        robot_name=robot.name,
        keypoint_names=robot.keypoint_names,
        events=sched.timeline.events(n_frames, fps),
        event_names=EVENT_NAMES,
        meta=meta,
    )


def simulate_study(
    n_trials: int = 32,
    trial_seconds: float = 280.0,
    fps: float = 60.0,
    split: tuple[int, int, int] = (24, 4, 4),
    n_subjects: int = 8,
    seed: int = 0,
    noise_std: float = 0.003,
) -> list[Trial]:
    """Simulate the HRC desktop-disassembly study (one person and a UR5e per trial).

    Args:
        n_trials: number of trials; must equal ``sum(split)``.
        trial_seconds: nominal length of one trial in seconds.
        fps: frame rate in Hz.
        split: numbers of train, val and test trials (the paper: 24/4/4).
        n_subjects: number of simulated people.
        seed: the whole study is a deterministic function of this seed.
        noise_std: RMS 3D tracking noise per joint in metres.

    Returns:
        ``n_trials`` trials with ``split`` set, train first.

    Raises:
        ValueError: if the split does not add up or a size is not positive.
    """
    split = tuple(int(s) for s in split)
    if len(split) != 3 or sum(split) != n_trials:
        raise ValueError(f"split {split} must have 3 entries summing to n_trials={n_trials}")
    if n_trials < 1 or n_subjects < 1 or trial_seconds <= 0 or fps <= 0:
        raise ValueError("n_trials, n_subjects, trial_seconds and fps must be positive")
    t_start = time.perf_counter()
    robot = RobotModel()
    subjects = sample_subjects(n_subjects, np.random.default_rng([seed, 1_000_003]))
    trials = [
        simulate_trial(i, subjects[sid], name, seed, trial_seconds, fps, noise_std, robot)
        for i, (name, sid) in enumerate(assign_subjects(split, n_subjects))
    ]
    log.info(
        "simulated %d trials (%d frames) in %.1f s",
        len(trials),
        sum(t.n_frames for t in trials),
        time.perf_counter() - t_start,
    )
    return trials
