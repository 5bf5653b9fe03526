"""GCN refiner baseline (refiner=gcn): the LTD / MotionDiff graph network over coordinate nodes.

Graph convolution (Mao et al. 2019, LTD): ``y = A (x W) + b`` with ``A`` a free learnable
``nodes x nodes`` matrix (no skeleton prior, no normalisation), ``x`` (B, nodes, F_in),
``W`` (F_in, F_out). Blocks: ``GC -> BN -> tanh -> dropout -> GC -> BN -> tanh -> dropout
(+ input)``, BatchNorm1d over the flattened ``nodes * features``. Network:
``GC(F_in -> hidden) -> BN -> tanh -> dropout -> num_stage blocks -> GC(hidden -> L)``.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from prediflow.models.refiners.base import RegressionRefiner


def node_mix(adjacency: Tensor, h: Tensor) -> Tensor:
    """``A h`` for every batch row, as one GEMM: (n, n) x (B, n, F) -> (B, n, F).

    ``adjacency @ h`` broadcasts into B small (n, n) x (n, F) products; stacking the rows as
    (n, B F) columns makes it one (n, n) x (n, B F) product. A GCN training step at batch 256,
    1 thread, quiet 2-core AMD EPYC (stop 20, docs/results.md): 1.13x at the handover shapes
    (D = 102), 0.98x at hrc_sim's (D = 72). Same values as ``torch.einsum("ij,bjf->bif")``.
    """
    B, n, F = h.shape
    mixed = adjacency @ h.transpose(0, 1).reshape(n, B * F)  # (n, B F)
    return mixed.view(n, B, F).transpose(0, 1)  # (B, n, F)


class GraphConvolution(nn.Module):
    """``y = A (x W) + b`` with learnable ``A`` (nodes, nodes), initialised U(+-1/sqrt(F_out)).

    Args:
        in_features: F_in.
        out_features: F_out.
        n_nodes: number of graph nodes.
    """

    def __init__(self, in_features: int, out_features: int, n_nodes: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(in_features, out_features))
        self.adjacency = nn.Parameter(torch.empty(n_nodes, n_nodes))
        self.bias = nn.Parameter(torch.empty(out_features))
        bound = 1.0 / math.sqrt(out_features)
        for p in (self.weight, self.adjacency, self.bias):
            nn.init.uniform_(p, -bound, bound)

    def forward(self, x: Tensor) -> Tensor:
        """Convolve (B, nodes, F_in) -> (B, nodes, F_out)."""
        return node_mix(self.adjacency, x @ self.weight) + self.bias


class GCBlock(nn.Module):
    """Residual pair of graph convolutions with BatchNorm, tanh and dropout.

    Args:
        features: F, input = output feature size.
        n_nodes: number of nodes.
        dropout: dropout probability.
    """

    def __init__(self, features: int, n_nodes: int, dropout: float) -> None:
        super().__init__()
        self.gc1 = GraphConvolution(features, features, n_nodes)
        self.bn1 = nn.BatchNorm1d(n_nodes * features)
        self.gc2 = GraphConvolution(features, features, n_nodes)
        self.bn2 = nn.BatchNorm1d(n_nodes * features)
        self.act = nn.Tanh()
        self.drop = nn.Dropout(dropout)

    def _layer(self, gc: GraphConvolution, bn: nn.BatchNorm1d, x: Tensor) -> Tensor:
        y = gc(x)  # (B, nodes, F)
        y = bn(y.flatten(1)).view_as(y)  # BN over nodes * F
        return self.drop(self.act(y))

    def forward(self, x: Tensor) -> Tensor:
        """Apply the block: (B, nodes, F) -> (B, nodes, F)."""
        return x + self._layer(self.gc2, self.bn2, self._layer(self.gc1, self.bn1, x))


class GCNRefiner(RegressionRefiner):
    """Deterministic GCN refiner regressing ``alpha dY`` (MotionDiff's refiner, adapted).

    Nodes are coordinates: the D = 3J human coordinates, plus the Dr robot coordinates when
    ``robot_dim`` is set. A human node's features are its L DCT coefficients in ``y_init``,
    followed (``use_history=True``) by its L coefficients in ``cond_h``; a robot node's are its L
    coefficients in ``cond_r``, twice (its only trajectory is the padded observation, which plays
    both roles). The output keeps the human nodes: ``alpha dY = gamma GCN(.)[:D]^T`` (B, L, D).

    Differences from MotionDiff, on purpose: it predicts the residual directly and is trained like
    ``refiner=det`` with ``mean (f - alpha dY)^2`` (no best-of-many or diversity terms; plain,
    deterministic). ``gamma`` is a learnable scalar initialised to ``gamma`` (MotionDiff's fixed
    0.01 scales a residual in metres; here the target has unit variance, hence 1.0), and the last
    graph convolution is zero-initialised so ``refine`` returns ``y_init`` exactly at init.
    ``m`` is ignored (S = N for both aggregations). Call ``eval()`` before refining (BatchNorm).

    Args:
        n_dct: L, DCT coefficients.
        dim: D = 3J human coordinates.
        robot_dim: Dr = 3K robot coordinates, or None.
        hidden: hidden features per node (paper/LTD 256).
        num_stage: number of residual GC blocks (12).
        dropout: dropout probability (0.5).
        use_history: also feed the ``cond_h`` coefficients to each human node.
        gamma: initial value of the learnable output scale.
    """

    def __init__(
        self,
        n_dct: int,
        dim: int,
        robot_dim: int | None = None,
        hidden: int = 256,
        num_stage: int = 12,
        dropout: float = 0.5,
        use_history: bool = True,
        gamma: float = 1.0,
    ) -> None:
        super().__init__(n_dct, dim, robot_dim)
        self.use_history = use_history
        n_nodes = dim + (robot_dim or 0)
        in_features = n_dct * (2 if use_history else 1)
        self.gc_in = GraphConvolution(in_features, hidden, n_nodes)
        self.bn_in = nn.BatchNorm1d(n_nodes * hidden)
        self.act = nn.Tanh()
        self.drop = nn.Dropout(dropout)
        self.blocks = nn.ModuleList(GCBlock(hidden, n_nodes, dropout) for _ in range(num_stage))
        self.gc_out = GraphConvolution(hidden, n_dct, n_nodes)
        self.gamma = nn.Parameter(torch.tensor(float(gamma)))
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """Zero the last graph convolution's W and b so the predicted residual starts at 0."""
        nn.init.zeros_(self.gc_out.weight)
        nn.init.zeros_(self.gc_out.bias)

    def predict_scaled_residual(
        self, y_init: Tensor, cond_h: Tensor, cond_r: Tensor | None
    ) -> Tensor:
        """Predict ``alpha dY``: (B, L, D)."""
        human = [y_init, cond_h] if self.use_history else [y_init]
        x = torch.cat(human, dim=1).transpose(1, 2)  # (B, D, F_in)
        if cond_r is not None:
            robot = [cond_r, cond_r] if self.use_history else [cond_r]
            x = torch.cat([x, torch.cat(robot, dim=1).transpose(1, 2)], dim=1)  # (B, nodes, F_in)
        y = self.gc_in(x)  # (B, nodes, hidden)
        y = self.drop(self.act(self.bn_in(y.flatten(1)).view_as(y)))
        for blk in self.blocks:
            y = blk(y)
        y = self.gamma * self.gc_out(y)  # (B, nodes, L)
        return y[:, : self.dim].transpose(1, 2)  # (B, L, D)
