"""RobotModel: FK against the UR5e DH equations, any-URDF keypoints and links, IK."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from prediflow.data.robot import RobotModel, default_urdf_path

# Universal Robots, "DH parameters for calculations of kinematics and dynamics", UR5e.
DH_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
DH_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
TIP = 0.15


def dh_frames(q: np.ndarray) -> np.ndarray:
    """Standard DH, T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i): the 7 frames 0..6, (7, 4, 4)."""
    frames = [np.eye(4)]
    for th, d, a, al in zip(q, DH_D, DH_A, DH_ALPHA, strict=True):
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        step = np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        frames.append(frames[-1] @ step)
    return np.stack(frames)


@pytest.fixture(scope="module")
def ur5e() -> RobotModel:
    return RobotModel()


def test_ur5e_fk_matches_dh(ur5e):
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (64, 6))
    kp = ur5e.forward(q)  # (64, K, 3)
    assert kp.shape == (64, 8, 3)
    for b in range(len(q)):
        frames = dh_frames(q[b])
        want = np.concatenate([frames[:, :3, 3], (frames[6] @ [0, 0, TIP, 1])[None, :3]])
        np.testing.assert_allclose(kp[b], want, atol=1e-5)
    # Orientation of the flange too (keypoint 6 = DH frame 6).
    tf = ur5e.transforms(torch.as_tensor(q))  # (K, B, 4, 4)
    for b in range(4):
        np.testing.assert_allclose(tf[6, b, :3, :3].numpy(), dh_frames(q[b])[6, :3, :3], atol=1e-5)


def test_ur5e_properties(ur5e):
    assert ur5e.n_dof == 6
    assert ur5e.keypoint_names[0] == "base_link" and ur5e.keypoint_names[-1] == "tool_tip"
    assert ur5e.links == tuple((i, i + 1) for i in range(7))
    assert np.all(ur5e.q_high > 0) and np.all(ur5e.q_low < 0)
    assert "DH parameters for calculations" in default_urdf_path().read_text()


def test_forward_batch_shapes_and_torch(ur5e):
    q = torch.zeros(2, 3, 6, dtype=torch.float32)
    kp = ur5e.forward(q)
    assert kp.shape == (2, 3, 8, 3) and kp.dtype == torch.float32
    with pytest.raises(ValueError, match="Q=6"):
        ur5e.forward(np.zeros((4, 5)))


TWO_LINK = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/><link name="upper"/><link name="lower"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="upper"/><child link="lower"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="fix" type="fixed"><parent link="lower"/><child link="tip"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/></joint>
</robot>
"""


def test_any_urdf_two_link(tmp_path):
    path = tmp_path / "two_link.urdf"
    path.write_text(TWO_LINK)
    robot = RobotModel(str(path))
    assert robot.n_dof == 2 and robot.name == "two_link"
    assert set(robot.keypoint_names) == {"base", "upper", "lower", "tip"}
    q = np.array([[0.3, -0.7]])
    kp = dict(zip(robot.keypoint_names, robot.forward(q)[0], strict=True))
    elbow = np.array([0.5 * np.cos(0.3), 0.5 * np.sin(0.3), 0.1])
    tip = elbow + 0.3 * np.array([np.cos(-0.4), np.sin(-0.4), 0.0])
    np.testing.assert_allclose(kp["lower"], elbow, atol=1e-6)
    np.testing.assert_allclose(kp["tip"], tip, atol=1e-6)
    sub = RobotModel(str(path), keypoint_links=["base", "tip"])
    assert sub.links == ((0, 1),)  # the nearest keypoint ancestor of tip is base
    with pytest.raises(ValueError, match="not in the URDF"):
        RobotModel(str(path), keypoint_links=["nope"])
    # Position-only IK on the planar arm.
    q_ik = robot.ik(tip[None], np.array([0.1, -0.2]), down_weight=0.0)
    np.testing.assert_allclose(robot.forward(q_ik)[0, -1], tip, atol=1e-4)


def test_ur5e_ik_reaches_targets_gripper_down(ur5e):
    seed = np.array([np.pi + 0.87, -1.5, 2.0, -2.1, -np.pi / 2, 0.0])
    rng = np.random.default_rng(1)
    targets = np.stack(
        [rng.uniform(0.35, 0.65, 16), rng.uniform(-0.2, 0.35, 16), rng.uniform(0.05, 0.4, 16)], -1
    )
    q = ur5e.ik(targets, seed)
    assert q.shape == (16, 6)
    kp = ur5e.forward(q)
    np.testing.assert_allclose(kp[:, -1], targets, atol=1e-4)
    tool = kp[:, -1] - kp[:, -2]
    tool /= np.linalg.norm(tool, axis=-1, keepdims=True)
    assert np.all(tool[:, 2] < -0.99)  # pointing down
    assert np.all(kp[:, 2, 2] > 0.3)  # elbow up, away from the table
