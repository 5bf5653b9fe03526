"""Coarse stochastic predictors on the DCT of the full window (TransFusion lineage, DLow).

Built by Hydra ``_target_`` (e.g. ``prediflow.models.predictors.SwiftDiff``); no registry.
"""

from prediflow.models.predictors.base import (
    DiffusionPredictor,
    FrozenPredictor,
    Predictor,
    n_params,
)
from prediflow.models.predictors.diffusion import (
    GaussianDiffusion,
    complete_history,
    cosine_alpha_hat,
    ddim_timesteps,
    history_projector,
)
from prediflow.models.predictors.distill import (
    Distiller,
    direct_loss,
    one_step_teacher_loss,
    student_loss,
)
from prediflow.models.predictors.dlow import DLow, DLowMapping, MotionVAE
from prediflow.models.predictors.humanmac import HumanMAC, HumanMACNet
from prediflow.models.predictors.swiftdiff import MotionMLP, SwiftDiff
from prediflow.models.predictors.transfusion import TransFusion, TransFusionNet

__all__ = [
    "DLow",
    "DLowMapping",
    "DiffusionPredictor",
    "Distiller",
    "FrozenPredictor",
    "GaussianDiffusion",
    "HumanMAC",
    "HumanMACNet",
    "MotionMLP",
    "MotionVAE",
    "Predictor",
    "SwiftDiff",
    "TransFusion",
    "TransFusionNet",
    "complete_history",
    "cosine_alpha_hat",
    "ddim_timesteps",
    "direct_loss",
    "history_projector",
    "n_params",
    "one_step_teacher_loss",
    "student_loss",
]
