"""Refiners: map coarse DCT predictions to refined ones (see docs/CONTRACTS.md)."""

from prediflow.models.refiners.base import (
    InteractionSETransformerNet,
    Refiner,
    RegressionRefiner,
)
from prediflow.models.refiners.deterministic import DeterministicRefiner
from prediflow.models.refiners.energy import EnergyRefiner
from prediflow.models.refiners.flow import FlowRefiner
from prediflow.models.refiners.gcn import GCNRefiner
from prediflow.models.refiners.meanflow import MeanFlowRefiner

__all__ = [
    "DeterministicRefiner",
    "EnergyRefiner",
    "FlowRefiner",
    "GCNRefiner",
    "InteractionSETransformerNet",
    "MeanFlowRefiner",
    "Refiner",
    "RegressionRefiner",
]
