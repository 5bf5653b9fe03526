"""The refiner's training signal without Lightning: features, drafts, α; and :class:`Dims`."""

from __future__ import annotations

import pytest
import torch

from prediflow.flow import estimate_alpha
from prediflow.lit.refiner_module import RefinerModule
from prediflow.models.build import Dims, robot_conditioned
from prediflow.models.predictors.base import FrozenPredictor
from prediflow.models.predictors.swiftdiff import SwiftDiff
from prediflow.models.refiners import FlowRefiner
from prediflow.ops.dct import dct_matrix
from prediflow.ops.padding import pad_last_frame
from prediflow.pipeline import PrediFlow
from prediflow.residuals import coarse_draft, estimate_refiner_alpha, window_features

T_OBS, T_PRED, J, K, L = 4, 6, 2, 3, 5
NET = dict(latent=16, depth=1, n_heads=2, ff_dim=16, dropout=0.0)


def _pipeline() -> PrediFlow:
    torch.manual_seed(0)
    pred = SwiftDiff(T_OBS, T_PRED, J, L, latent=16, depth=1, dropout=0.0)
    ref = FlowRefiner(L, 3 * J, 3 * K, **NET)
    return PrediFlow(FrozenPredictor(pred), ref, T_OBS, T_PRED, L, robot_cond=True)


def _batches(n: int) -> list[dict[str, torch.Tensor]]:
    g = torch.Generator().manual_seed(1)
    T = T_OBS + T_PRED
    return [
        {
            "human": torch.randn(3, T, J, 3, generator=g),
            "robot": torch.randn(3, T, K, 3, generator=g),
        }
        for _ in range(n)
    ]


def test_window_features_are_the_dct_of_the_window_and_of_the_padded_observation() -> None:
    model, (batch,) = _pipeline(), _batches(1)
    f = window_features(model, batch)
    mat = dct_matrix(T_OBS + T_PRED, L)  # (L, T)
    human = batch["human"].flatten(-2)  # (B, T, 3J)
    torch.testing.assert_close(f["y"], mat @ human)
    padded = pad_last_frame(human[:, :T_OBS], T_OBS + T_PRED)  # (B, T, 3J)
    torch.testing.assert_close(f["cond_h"], mat @ padded)
    assert f["cond_r"].shape == (3, L, 3 * K)


def test_alpha_is_one_over_the_std_of_the_first_batches_residuals() -> None:
    model, batches = _pipeline(), _batches(3)
    torch.manual_seed(5)
    alpha = estimate_refiner_alpha(model, batches, n_batches=2, scale=2.0)
    torch.manual_seed(5)  # the same drafts, by hand, from the first two batches only
    res = []
    for batch in batches[:2]:
        f = window_features(model, batch)
        res.append(f["y"] - coarse_draft(model, f["cond_h"]))
    assert alpha == 2.0 * estimate_alpha(torch.cat(res))


def test_the_module_refuses_to_fit_without_alpha_and_set_alpha_reaches_the_ema() -> None:
    model = _pipeline()
    module = RefinerModule(model, ema_decay=0.9)
    with pytest.raises(ValueError, match="alpha is not set"):
        module.on_fit_start()
    module.set_alpha(3.0)
    module.on_fit_start()
    assert float(model.refiner.alpha) == 3.0 and float(module.ema.alpha) == 3.0


def test_dims_round_trip_through_a_model_file_mapping() -> None:
    dims = Dims(t_obs=30, t_pred=60, n_dct=20, n_joints=24, n_keypoints=7, fps=60)
    stored = dims.as_dict()
    assert list(stored) == ["t_obs", "t_pred", "n_dct", "n_joints", "n_keypoints", "fps"]
    assert Dims.of(stored) == dims and Dims.of(dims) is dims
    assert dims.n_frames == 90 and dims.robot_dim(True) == 21 and dims.robot_dim(False) is None
    old = Dims.of({k: v for k, v in stored.items() if k != "fps"})  # files before fps existed
    assert old.fps is None and "fps" not in old.as_dict()
    with pytest.raises(ValueError, match="n_joints"):
        Dims.of({"t_obs": 30, "t_pred": 60, "n_dct": 20})
    with pytest.raises(ValueError, match="no robot stream"):
        Dims(30, 60, 20, 24).robot_dim(True)


def test_robot_conditioned_needs_a_refiner() -> None:
    assert robot_conditioned({"robot_cond": True, "refiner": {"name": "flow"}})
    assert not robot_conditioned({"robot_cond": True, "refiner": {"name": "none"}})
    assert not robot_conditioned({"robot_cond": False, "refiner": {"name": "flow"}})
    assert not robot_conditioned({"robot_cond": True})


def test_the_pipeline_takes_robot_conditioning_from_the_refiner() -> None:
    model = _pipeline()  # FlowRefiner built with robot_dim = 3K
    assert model.needs_robot and model.n_keypoints == K
    derived = PrediFlow(model.predictor, model.refiner, T_OBS, T_PRED, L)
    assert derived.robot_cond and derived.n_keypoints == K
    with pytest.raises(ValueError, match="robot_cond=False but the refiner was built"):
        PrediFlow(model.predictor, model.refiner, T_OBS, T_PRED, L, robot_cond=False)
    plain = FlowRefiner(L, 3 * J, None, **NET)
    assert not PrediFlow(model.predictor, plain, T_OBS, T_PRED, L).needs_robot
