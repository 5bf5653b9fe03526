"""Robot kinematics from a URDF: batched forward kinematics to keypoints and a small IK.

The default model is the packaged UR5e (``prediflow/assets/ur5e.urdf``), built from Universal
Robots' published DH parameters; its link frames sit on the DH frames, so the keypoints are the
DH frame origins plus a gripper tip 0.15 m beyond the flange. Any URDF works: keypoints are link
origins, and the link segments join every keypoint to its nearest keypoint ancestor in the tree.
"""

from __future__ import annotations

import logging
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytorch_kinematics as pk
import torch

log = logging.getLogger(__name__)

UR5E_KEYPOINT_LINKS = (
    "base_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
    "flange",
    "tool_tip",
)


def default_urdf_path() -> Path:
    """Path of the packaged UR5e URDF."""
    return Path(__file__).resolve().parents[1] / "assets" / "ur5e.urdf"  # package data


class RobotModel:
    """Forward kinematics of a URDF robot to a fixed set of keypoints (link origins).

    Args:
        urdf_path: URDF file (default: the packaged UR5e).
        keypoint_links: names of the links whose origins are the keypoints, in output order
            (default: ``UR5E_KEYPOINT_LINKS`` for the packaged model, else every link in the
            order pytorch-kinematics lists them).

    Attributes:
        name: the URDF robot name.
        chain: the pytorch-kinematics chain (float64, CPU).
    """

    def __init__(self, urdf_path: str | None = None, keypoint_links: list[str] | None = None):
        path = default_urdf_path() if urdf_path is None else Path(urdf_path)
        text = path.read_text()
        self._urdf = text
        self.chain = pk.build_chain_from_urdf(text).to(dtype=torch.float64)
        self.name = ElementTree.fromstring(text).get("name", path.stem)
        link_names = self.chain.get_link_names()
        if keypoint_links is None:
            keypoint_links = list(UR5E_KEYPOINT_LINKS) if urdf_path is None else link_names
        missing = [k for k in keypoint_links if k not in link_names]
        if missing:
            raise ValueError(
                f"{path}: keypoint links {missing} not in the URDF links {link_names}"
            )
        self._keypoint_links = tuple(keypoint_links)
        self._frame_idx = self.chain.get_frame_indices(*keypoint_links)  # (K,)
        self._links = self._segments()
        low, high = self.chain.get_joint_limits()
        self.q_low = np.asarray(low, dtype=np.float64)
        self.q_high = np.asarray(high, dtype=np.float64)
        vel_low, vel_high = self.chain.get_joint_velocity_limits()
        self.v_max = np.maximum(np.abs(np.asarray(vel_low)), np.asarray(vel_high)).astype(float)
        self._serial = None  # built on the first ik() call

    @property
    def n_dof(self) -> int:
        """Q, the number of actuated joints."""
        return len(self.chain.get_joint_parameter_names())

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Q actuated joint names, in the order of ``q``."""
        return tuple(self.chain.get_joint_parameter_names())

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        """K keypoint names (the link names)."""
        return self._keypoint_links

    @property
    def links(self) -> tuple[tuple[int, int], ...]:
        """Pairs ``(parent, child)`` of keypoint indices forming the robot's link segments."""
        return self._links

    def _segments(self) -> tuple[tuple[int, int], ...]:
        """Join each keypoint to its nearest keypoint ancestor in the kinematic tree."""
        parent_of: dict[str, str] = {}

        def walk(frame, parent_name: str | None) -> None:
            if parent_name is not None:
                parent_of[frame.name] = parent_name
            for child in frame.children:
                walk(child, frame.name)

        walk(self.chain._root, None)
        index = {name: i for i, name in enumerate(self._keypoint_links)}
        pairs = []
        for name, i in index.items():
            up = parent_of.get(name)
            while up is not None and up not in index:
                up = parent_of.get(up)
            if up is not None:
                pairs.append((index[up], i))
        return tuple(sorted(pairs, key=lambda p: p[1]))

    def transforms(self, q: torch.Tensor) -> torch.Tensor:
        """Homogeneous transforms of the keypoint links.

        Args:
            q: (B, Q) joint angles (float64).

        Returns:
            (K, B, 4, 4) link-to-base transforms.
        """
        all_tf = self.chain.forward_kinematics_tensor(q)  # (F, B, 4, 4)
        return all_tf[self._frame_idx]

    def forward(self, q: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        """Keypoint positions for joint angles (one batched FK call).

        Args:
            q: (..., Q) joint angles in radians, numpy or torch.

        Returns:
            (..., K, 3) keypoints in the robot-base frame, same array type and dtype as ``q``.
        """
        is_np = isinstance(q, np.ndarray)
        qt = torch.as_tensor(q)
        if qt.shape[-1] != self.n_dof:
            raise ValueError(f"q must be (..., Q={self.n_dof}), got {tuple(qt.shape)}")
        lead = qt.shape[:-1]
        flat = qt.reshape(-1, self.n_dof).to(torch.float64)  # (B, Q)
        pos = self.transforms(flat)[..., :3, 3].permute(1, 0, 2)  # (B, K, 3)
        pos = pos.reshape(*lead, len(self._keypoint_links), 3)
        if is_np:
            return pos.numpy().astype(q.dtype if q.dtype.kind == "f" else np.float64)
        return pos.to(qt.dtype if qt.is_floating_point() else torch.float64)

    __call__ = forward

    def ik(
        self,
        target_pos: np.ndarray,
        q_init: np.ndarray,
        tip_link: str | None = None,
        down_weight: float = 0.5,
        rest_weight: float = 0.02,
        damping: float = 0.05,
        n_iter: int = 100,
        tol: float = 1e-4,
    ) -> np.ndarray:
        """Damped-least-squares IK for the tool-tip position, batched.

        Each step solves ``(J^T W J + (damping^2 + rest^2) I) dq = J^T W e + rest^2 (q_init - q)``
        with ``e`` the position error stacked with a soft orientation error that turns the tip's
        z axis to point down (``z x (-e_z)``, weight ``down_weight``); the small pull to
        ``q_init`` keeps every solution on the seed's branch (elbow up, wrist down on the UR5e).

        Args:
            target_pos: (..., 3) tip targets in the base frame.
            q_init: (Q,) or (..., Q) seed configuration.
            tip_link: link whose origin is placed (default: the last keypoint).
            down_weight: weight of the gripper-down objective (0 disables it).
            rest_weight: weight of the pull to the seed.
            damping: Levenberg damping.
            n_iter: maximum iterations.
            tol: position tolerance in metres for early stopping.

        Returns:
            (..., Q) joint angles within the joint limits.
        """
        tip_link = self._keypoint_links[-1] if tip_link is None else tip_link
        if self._serial is None or self._serial[0] != tip_link:
            serial = pk.build_serial_chain_from_urdf(self._urdf, tip_link).to(dtype=torch.float64)
            if len(serial.get_joint_parameter_names()) != self.n_dof:
                raise ValueError(f"ik: not every joint of the robot moves link {tip_link!r}")
            self._serial = (tip_link, serial)
        serial = self._serial[1]
        target = torch.as_tensor(np.asarray(target_pos, dtype=np.float64))
        lead = target.shape[:-1]
        tgt = target.reshape(-1, 3)  # (B, 3)
        seed = torch.as_tensor(np.asarray(q_init, dtype=np.float64)).expand(*lead, self.n_dof)
        seed = seed.reshape(-1, self.n_dof).clone()  # (B, Q)
        q = seed.clone()
        low, high = torch.as_tensor(self.q_low), torch.as_tensor(self.q_high)
        w = torch.tensor([1.0, 1.0, 1.0, down_weight, down_weight, down_weight], dtype=q.dtype)
        eye = torch.eye(self.n_dof, dtype=q.dtype)
        down = torch.tensor([0.0, 0.0, -1.0], dtype=q.dtype).expand_as(tgt)
        for it in range(n_iter):
            # The pull to the seed only steers the first half; the second half converges exactly.
            rest = rest_weight if it < n_iter // 2 else 0.0
            jac, tf = serial.jacobian(q, ret_eef_pose=True)  # (B, 6, Q), (B, 4, 4)
            e_pos = tgt - tf[:, :3, 3]  # (B, 3)
            e_rot = torch.cross(tf[:, :3, 2], down, dim=-1)  # (B, 3) small-angle rotation error
            rot_ok = down_weight == 0 or bool((e_rot.norm(dim=-1) < 10 * tol).all())
            if rest == 0.0 and rot_ok and bool((e_pos.norm(dim=-1) < tol).all()):
                break
            err = torch.cat([e_pos, e_rot], dim=-1)  # (B, 6)
            jtw = jac.transpose(1, 2) * w  # (B, Q, 6)
            lhs = jtw @ jac + (damping**2 + rest**2) * eye  # (B, Q, Q)
            rhs = (jtw @ err[..., None])[..., 0] + rest**2 * (seed - q)  # (B, Q)
            dq = torch.linalg.solve(lhs, rhs)
            dq = dq * (0.5 / dq.abs().amax(-1, keepdim=True).clamp(min=0.5))  # step <= 0.5 rad
            q = torch.minimum(torch.maximum(q + dq, low), high)
        return q.reshape(*lead, self.n_dof).numpy()
