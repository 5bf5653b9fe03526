"""Shared refiner plumbing and the interaction-aware SE-Transformer network.

Every refiner maps coarse predictions ``Y_init`` (DCT coefficients of the full window) to refined
ones ``Y_init + dY`` with residuals ``dY``. They share:

* a persistent scalar buffer ``alpha`` (saved in the ``state_dict``, hence in checkpoints), set
  once with :meth:`Refiner.set_alpha` from :func:`prediflow.flow.estimate_alpha` on training
  residuals; every network works with ``alpha * dY``, which has unit variance on the training set;
* input validation, including the robot condition rule: ``cond_r`` is required iff the refiner was
  built with ``robot_dim``;
* :meth:`Refiner.refine`, which draws every residual in one batched forward pass under
  ``torch.inference_mode`` and aggregates them (``agg="mean"`` or ``"all"``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from prediflow.models.nn import SETransformer, TimestepEmbedding

AGGREGATIONS = ("mean", "all")


@dataclass(frozen=True)
class SharedInputs:
    """The network input shared by the rows of one group (one coarse prediction's M residuals).

    Attributes:
        cond_tokens: (G, 2, latent) ``[Embed(Flat(cond_h)), Embed(Flat(y_init))]``, before the
            time embedding is added.
        mods: per block the six (G, latent) AdaLN vectors of the robot condition, or None for a
            network without robot conditioning.
    """

    cond_tokens: Tensor
    mods: list[tuple[Tensor, ...]] | None

    @property
    def groups(self) -> int:
        """G, the number of groups."""
        return self.cond_tokens.shape[0]


class InteractionSETransformerNet(nn.Module):
    """PrediFlow's refiner network (paper Fig. 2b/c): SE-Transformer with condition tokens + AdaLN.

    Tokens (B, L + 2, latent)::

        [Embed(Flat(cond_h)) + E_t(t), Embed(Flat(y_init)) + E_t(t), Embed(y_tok_1..L)] + P

    with ``Embed(Flat(.))`` a Linear(L D -> latent), ``Embed(y_tok_l)`` a Linear(D -> latent) per
    DCT coefficient, ``E_t`` the flow-time embedding (omitted when ``use_time=False``) and ``P`` a
    learned positional embedding. The robot condition ``C_r = MLP(Flat(cond_r))`` (Linear(L Dr ->
    latent), SiLU, Linear) modulates every block through AdaLN-Zero. A zero-initialised
    Linear(latent -> D) maps the last L tokens to the output, so the network outputs 0 at init.

    Everything but ``y_tok`` and ``t`` (the two condition embeddings and the AdaLN vectors) is a
    function of ``(y_init, cond_h, cond_r)``: :meth:`shared_inputs` computes it once per coarse
    prediction and :meth:`forward_shared` runs that prediction's M sequences on it (issue #17).
    The network computes in its parameters' dtype (bfloat16 after
    ``PrediFlow.to_inference(dtype=torch.bfloat16)``) and returns the caller's dtype; for
    float32 parameters and inputs the casts are no-ops.

    Args:
        n_dct: L, DCT coefficients per sequence.
        dim: D = 3J, human coordinates.
        robot_dim: Dr = 3K robot coordinates, or None for no robot conditioning (plain blocks).
        latent: token size.
        depth: number of SE-Transformer blocks (odd).
        n_heads: attention heads.
        ff_dim: FFN hidden size.
        dropout: dropout probability.
        se_reduction: SE reduction ratio.
        t_scale: multiplier of ``t in [0, 1]`` in the time embedding (flow_matching #17).
        use_time: whether the network takes a time input (False for the deterministic refiner).
    """

    def __init__(
        self,
        n_dct: int,
        dim: int,
        robot_dim: int | None,
        latent: int = 512,
        depth: int = 7,
        n_heads: int = 8,
        ff_dim: int = 1024,
        dropout: float = 0.2,
        se_reduction: int = 4,
        t_scale: float = 1000.0,
        use_time: bool = True,
    ) -> None:
        super().__init__()
        self.n_dct, self.dim, self.robot_dim = n_dct, dim, robot_dim
        self.use_time = use_time
        self.coeff_embed = nn.Linear(dim, latent)
        self.hist_embed = nn.Linear(n_dct * dim, latent)
        self.init_embed = nn.Linear(n_dct * dim, latent)
        self.time_embed = TimestepEmbedding(latent, t_scale) if use_time else None
        self.robot_embed = None
        if robot_dim is not None:
            self.robot_embed = nn.Sequential(
                nn.Linear(n_dct * robot_dim, latent), nn.SiLU(), nn.Linear(latent, latent)
            )
        self.pos_embed = nn.Parameter(torch.empty(n_dct + 2, latent))
        self.transformer = SETransformer(
            n_dct + 2,
            latent,
            depth,
            n_heads,
            ff_dim,
            dropout,
            se_reduction,
            cond_dim=None if robot_dim is None else latent,
        )
        self.head = nn.Linear(latent, dim)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """Draw the positional embedding from N(0, 1) (TransFusion); zero the output head."""
        nn.init.normal_(self.pos_embed)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def shared_inputs(
        self, y_init: Tensor, cond_h: Tensor, cond_r: Tensor | None = None
    ) -> SharedInputs:
        """Embed what the M sequences of one coarse prediction share, for G coarse predictions.

        Args:
            y_init: (G, L, D) coarse predictions.
            cond_h: (G, L, D) DCT of the padded human observation.
            cond_r: (G, L, Dr) DCT of the padded robot observation, iff built with ``robot_dim``.

        Returns:
            The (G, 2, latent) condition tokens and the blocks' (G, latent) AdaLN vectors.
        """
        G = y_init.shape[0]
        w = self.head.weight.dtype
        c_h = self.hist_embed(cond_h.to(w).reshape(G, -1))  # (G, latent)
        c_init = self.init_embed(y_init.to(w).reshape(G, -1))  # (G, latent)
        mods = None
        if self.robot_embed is not None:
            if cond_r is None:
                raise ValueError(f"this network has robot_dim={self.robot_dim} and needs cond_r")
            c_r = self.robot_embed(cond_r.to(w).reshape(G, -1))  # (G, latent)
            mods = self.transformer.modulations(c_r)  # depth x 6 x (G, latent)
        return SharedInputs(torch.stack([c_h, c_init], dim=1), mods)  # (G, 2, latent)

    def forward_shared(
        self, y_tok: Tensor, shared: SharedInputs, t: Tensor | None = None
    ) -> Tensor:
        """Run B = G g sequences on G groups' shared inputs; rows (G, g) of a group are adjacent.

        Args:
            y_tok: (B, L, D) per-coefficient input tokens, the g rows of each group adjacent.
            shared: :meth:`shared_inputs` of the G groups.
            t: (G,) flow times, one per group (every row of a group is at the same time), iff
                built with ``use_time``.

        Returns:
            (B, L, D) output for the L coefficient tokens, in ``y_tok``'s dtype.
        """
        B, G = y_tok.shape[0], shared.groups
        if B % G:
            raise ValueError(f"{B} sequences cannot be split into {G} groups")
        cond_tok = shared.cond_tokens  # (G, 2, latent)
        if self.time_embed is not None:
            if t is None:
                raise ValueError("this network needs a time input t (B,)")
            cond_tok = cond_tok + self.time_embed(t)[:, None]  # (G, 2, latent)
        elif t is not None:
            raise ValueError("this network was built with use_time=False")
        if B != G:
            cond_tok = cond_tok.repeat_interleave(B // G, dim=0)  # (B, 2, latent)
        coeff_tok = self.coeff_embed(y_tok.to(self.head.weight.dtype))  # (B, L, latent)
        tokens = torch.cat([cond_tok, coeff_tok], dim=1) + self.pos_embed[None]  # (B, L+2, lat)
        out = self.transformer(tokens, mods=shared.mods)  # (B, L + 2, latent)
        return self.head(out[:, 2:]).to(y_tok.dtype)  # (B, L, D)

    def forward(
        self,
        y_tok: Tensor,
        y_init: Tensor,
        cond_h: Tensor,
        cond_r: Tensor | None = None,
        t: Tensor | None = None,
    ) -> Tensor:
        """Predict a (B, L, D) output (a velocity or a scaled residual).

        Args:
            y_tok: (B, L, D) per-coefficient input tokens (noisy residual ``Y_t``, or ``y_init``).
            y_init: (B, L, D) coarse prediction.
            cond_h: (B, L, D) DCT of the padded human observation.
            cond_r: (B, L, Dr) DCT of the padded robot observation, iff built with ``robot_dim``.
            t: (B,) flow times, iff built with ``use_time``.

        Returns:
            (B, L, D) output for the L coefficient tokens.
        """
        return self.forward_shared(y_tok, self.shared_inputs(y_init, cond_h, cond_r), t)


class Refiner(nn.Module, ABC):
    """Base class of all refiners: alpha buffer, validation and the batched ``refine`` path.

    Subclasses implement :meth:`_loss` and :meth:`_sample_residuals`.

    Args:
        n_dct: L, DCT coefficients per sequence.
        dim: D = 3J, human coordinates.
        robot_dim: Dr = 3K robot coordinates, or None for a refiner without robot conditioning.
    """

    def __init__(self, n_dct: int, dim: int, robot_dim: int | None) -> None:
        super().__init__()
        if robot_dim is not None and robot_dim < 1:
            raise ValueError(f"robot_dim must be positive or None, got {robot_dim}")
        self.n_dct, self.dim, self.robot_dim = n_dct, dim, robot_dim
        # NaN means "never set"; persistent so that alpha travels with the checkpoint.
        self.register_buffer("alpha", torch.tensor(float("nan")))

    # ----------------------------------------------------------------------------- alpha
    def set_alpha(self, value: float) -> None:
        """Set the residual scale ``alpha`` (usually ``estimate_alpha(train residuals)``).

        Raises:
            ValueError: if ``value`` is not a finite positive number.
        """
        value = float(value)
        if not math.isfinite(value) or value <= 0:
            raise ValueError(f"alpha must be finite and positive, got {value}")
        self.alpha.fill_(value)

    def warm_start_state(self, state: dict[str, Tensor]) -> dict[str, Tensor]:
        """Another refiner's state dict, renamed for this one (``init_refiner``).

        Identity here; a refiner that wraps a module of the network it extends renames its keys
        (:meth:`MeanFlowRefiner.warm_start_state`).
        """
        return state

    def _checked_alpha(self) -> Tensor:
        if not torch.isfinite(self.alpha):
            raise RuntimeError(
                f"{type(self).__name__}.alpha was never set: call set_alpha(estimate_alpha("
                "train_residuals)) before training (or load a checkpoint that has it)"
            )
        return self.alpha

    # ------------------------------------------------------------------------ validation
    def _check_conditions(self, cond_h: Tensor, cond_r: Tensor | None) -> None:
        L, D, Dr = self.n_dct, self.dim, self.robot_dim
        if cond_h.dim() != 3 or cond_h.shape[1:] != (L, D):
            raise ValueError(f"cond_h must be (B, {L}, {D}), got {tuple(cond_h.shape)}")
        if Dr is None and cond_r is not None:
            raise ValueError("cond_r was given but this refiner has robot_dim=None")
        if Dr is not None:
            if cond_r is None:
                raise ValueError(
                    f"this refiner has robot_dim={Dr} and needs cond_r (B, {L}, {Dr})"
                )
            if cond_r.shape != (cond_h.shape[0], L, Dr):
                raise ValueError(
                    f"cond_r must be ({cond_h.shape[0]}, {L}, {Dr}), got {tuple(cond_r.shape)}"
                )

    def _check_y(self, name: str, y: Tensor, lead: tuple[int, ...]) -> None:
        want = (*lead, self.n_dct, self.dim)
        if tuple(y.shape) != want:
            raise ValueError(f"{name} must have shape {want}, got {tuple(y.shape)}")

    # ---------------------------------------------------------------------- public API
    def loss(
        self, y: Tensor, y_init: Tensor, cond_h: Tensor, cond_r: Tensor | None = None
    ) -> Tensor:
        """Training loss for one coarse prediction per window.

        Args:
            y: (B, L, D) ground-truth DCT coefficients.
            y_init: (B, L, D) coarse prediction.
            cond_h: (B, L, D) DCT of the padded human observation.
            cond_r: (B, L, Dr) DCT of the padded robot observation, iff ``robot_dim`` is set.

        Returns:
            Scalar loss.

        Raises:
            ValueError: on bad shapes or a missing/extra robot condition.
            RuntimeError: if ``alpha`` was never set.
        """
        self._check_conditions(cond_h, cond_r)
        self._check_y("y", y, (cond_h.shape[0],))
        self._check_y("y_init", y_init, (cond_h.shape[0],))
        return self._loss(y, y_init, cond_h, cond_r, self._checked_alpha())

    def refine_residuals(
        self,
        y_init: Tensor,
        cond_h: Tensor,
        cond_r: Tensor | None,
        m: int,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Draw the (unscaled) residuals of every coarse prediction, in one batched pass.

        Args:
            y_init: (B, N, L, D) coarse predictions.
            cond_h: (B, L, D) human condition.
            cond_r: (B, L, Dr) robot condition or None.
            m: M residuals per coarse prediction (``>= 1``).
            generator: optional RNG for the source noise (on ``y_init``'s device).

        Returns:
            (B, N, M', L, D) residuals ``dY`` with ``M' = M`` for stochastic refiners and 1 for
            deterministic ones.
        """
        if not isinstance(m, int) or m < 1:
            raise ValueError(f"m must be an int >= 1, got {m!r}")
        self._check_conditions(cond_h, cond_r)
        if y_init.dim() != 4:
            raise ValueError(f"y_init must be (B, N, L, D), got {tuple(y_init.shape)}")
        B, N = y_init.shape[:2]
        self._check_y("y_init", y_init, (cond_h.shape[0], N))
        alpha = self._checked_alpha()
        with torch.inference_mode():
            flat = y_init.reshape(B * N, self.n_dct, self.dim)  # (B N, L, D)
            h = cond_h.repeat_interleave(N, dim=0)  # (B N, L, D)
            r = None if cond_r is None else cond_r.repeat_interleave(N, dim=0)  # (B N, L, Dr)
            res = self._sample_residuals(flat, h, r, m, alpha, generator)  # (B N, M', L, D)
            return res.reshape(B, N, *res.shape[1:])  # (B, N, M', L, D)

    def refine(
        self,
        y_init: Tensor,
        cond_h: Tensor,
        cond_r: Tensor | None,
        m: int,
        agg: str = "mean",
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Refine N coarse predictions per window (paper Algorithm 2).

        Call ``eval()`` first so that dropout (and BatchNorm in the GCN) are in inference mode.

        Args:
            y_init: (B, N, L, D) coarse predictions.
            cond_h: (B, L, D) human condition.
            cond_r: (B, L, Dr) robot condition or None.
            m: M residuals per coarse prediction (``>= 1``).
            agg: ``"mean"`` adds the mean of the M residuals (S = N); ``"all"`` adds each one
                (S = N M' where M' = M for stochastic refiners, 1 for deterministic ones).
            generator: optional RNG for the source noise.

        Returns:
            (B, S, L, D) refined DCT coefficients.

        Raises:
            ValueError: for ``m < 1``, an unknown ``agg``, bad shapes or robot-condition misuse.
        """
        if agg not in AGGREGATIONS:
            raise ValueError(f"agg must be one of {AGGREGATIONS}, got {agg!r}")
        res = self.refine_residuals(y_init, cond_h, cond_r, m, generator)  # (B, N, M', L, D)
        with torch.inference_mode():
            if agg == "mean":
                return y_init + res.mean(dim=2)  # (B, N, L, D)
            B, N, M = res.shape[:3]
            out = y_init[:, :, None] + res  # (B, N, M', L, D)
            return out.reshape(B, N * M, self.n_dct, self.dim)  # (B, N M', L, D)

    # ------------------------------------------------------------------ subclass hooks
    @abstractmethod
    def _loss(
        self, y: Tensor, y_init: Tensor, cond_h: Tensor, cond_r: Tensor | None, alpha: Tensor
    ) -> Tensor:
        """Compute the scalar training loss on validated (B, L, D) inputs."""

    @abstractmethod
    def _sample_residuals(
        self,
        y_init: Tensor,
        cond_h: Tensor,
        cond_r: Tensor | None,
        m: int,
        alpha: Tensor,
        generator: torch.Generator | None,
    ) -> Tensor:
        """Map (B', L, D) inputs (B' = B N) to (B', M', L, D) unscaled residuals."""


class RegressionRefiner(Refiner):
    """A deterministic refiner regressing the scaled residual: ``loss = mean (f(.) - alpha dY)^2``.

    ``refine`` returns ``y_init + f(.) / alpha`` once per coarse prediction: M is ignored (only
    validated) and ``agg="all"`` also gives S = N samples.
    """

    @abstractmethod
    def predict_scaled_residual(
        self, y_init: Tensor, cond_h: Tensor, cond_r: Tensor | None
    ) -> Tensor:
        """Predict ``alpha dY`` (B, L, D) from (B, L, D) inputs."""

    def _loss(self, y, y_init, cond_h, cond_r, alpha):
        target = alpha * (y - y_init)  # (B, L, D)
        return (self.predict_scaled_residual(y_init, cond_h, cond_r) - target).pow(2).mean()

    def _sample_residuals(self, y_init, cond_h, cond_r, m, alpha, generator):
        return (self.predict_scaled_residual(y_init, cond_h, cond_r) / alpha)[:, None]
