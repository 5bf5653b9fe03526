"""Frame-by-frame inference: :class:`StreamingPredictor` buffers frames for a ``PrediFlow``."""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor

if TYPE_CHECKING:  # annotations only: prediflow.pipeline imports this module
    from prediflow.pipeline import PrediFlow


def check_frame(frame: Tensor, name: str, buffered: deque[Tensor]) -> None:
    """A streamed frame must be (P, 3), P >= 1, with the same P as the frames buffered."""
    if frame.dim() != 2 or frame.shape[-1] != 3 or frame.shape[0] == 0:
        raise ValueError(f"a {name} frame must be (P, 3) with P >= 1, got {tuple(frame.shape)}")
    if buffered and buffered[-1].shape != frame.shape:
        raise ValueError(
            f"a {name} frame of shape {tuple(frame.shape)} follows frames of shape "
            f"{tuple(buffered[-1].shape)}; call reset() to start a new stream"
        )


class StreamingPredictor:
    """Feed frames one at a time (e.g. at 60 Hz); predict once T_o aligned frames are buffered.

    The human and robot buffers always hold the same frames (the last T_o pushed ones).

    Gap policy: if the model uses the robot (:attr:`PrediFlow.needs_robot`) and a frame
    arrives without a robot frame, the frame cannot be aligned, so BOTH buffers are cleared,
    the frame is dropped and :attr:`n_gaps` is incremented; predictions resume once T_o new
    aligned frames have arrived. For a model without robot conditioning the robot argument is
    ignored. An invalid frame (wrong type, shape, joint count, NaN/inf) raises
    ``TypeError``/``ValueError`` and leaves the buffers untouched.

    Args:
        model: a :class:`PrediFlow`.
        n, m, agg: sampling settings passed to :meth:`PrediFlow.predict` (validated here);
            ``None``: the model's :attr:`PrediFlow.deploy` values (its model file's preset).

    Raises:
        ValueError: for bad ``n``, ``m`` or ``agg``.
    """

    def __init__(
        self,
        model: PrediFlow,
        n: int | None = None,
        m: int | None = None,
        agg: str | None = None,
    ) -> None:
        self.model = model
        self.n, self.m, self.agg = model.deploy.resolve(n, m, agg)
        self.n_gaps = 0
        self._human: deque[Tensor] = deque(maxlen=model.t_obs)
        self._robot: deque[Tensor] = deque(maxlen=model.t_obs)

    @property
    def ready(self) -> bool:
        """Whether T_o (aligned) frames have been received since the start or the last reset."""
        return len(self._human) == self.model.t_obs

    def reset(self) -> None:
        """Forget all buffered frames (e.g. at the start of a new stream)."""
        self._human.clear()
        self._robot.clear()

    def push(
        self,
        human: Tensor | np.ndarray,
        robot: Tensor | np.ndarray | None = None,
        predict: bool = True,
    ) -> Tensor | None:
        """Add one frame; return predictions once T_o aligned frames are buffered.

        Args:
            human: (J, 3) human poses of this frame (tensor or numpy, any float/int dtype).
            robot: (K, 3) robot keypoints of the same frame; ``None`` is a gap if the model
                uses the robot (see the class docstring), ignored otherwise.
            predict: ``False`` only buffers the frame. To fit a frame budget that one
                prediction exceeds, predict on every k-th frame and buffer the others.

        Returns:
            (S, T_p, J, 3) predicted futures, or ``None`` until T_o aligned frames arrived
            (and always with ``predict=False``).

        Raises:
            TypeError, ValueError: for an invalid frame (the buffers are not modified).
        """
        h = self.model.as_input(human, "human")
        check_frame(h, "human", self._human)
        if h.shape[0] != self.model.n_joints:
            raise ValueError(
                f"a human frame has {h.shape[0]} joints, the model expects {self.model.n_joints}"
            )
        r: Tensor | None = None
        if self.model.needs_robot:
            if robot is None:
                self.reset()
                self.n_gaps += 1
                return None
            r = self.model.as_input(robot, "robot")
            check_frame(r, "robot", self._robot)
            want = self.model.n_keypoints
            if want is not None and r.shape[0] != want:
                raise ValueError(
                    f"a robot frame has {r.shape[0]} keypoints, the model expects {want}"
                )
        self._human.append(h)
        if r is not None:
            self._robot.append(r)
        if not self.ready or not predict:
            return None
        robot_obs = torch.stack(list(self._robot)) if r is not None else None  # (T_o, K, 3)
        return self.model.predict(
            torch.stack(list(self._human)), robot_obs, n=self.n, m=self.m, agg=self.agg
        )
