"""Reusable network blocks: time embedding, AdaLN-Zero modulation, the SE-Transformer."""

from prediflow.models.nn.adaln import AdaLNModulation, modulate
from prediflow.models.nn.embeddings import TimestepEmbedding, sinusoidal_embedding
from prediflow.models.nn.se_transformer import SEBlock, SETransformer, TokenSE

__all__ = [
    "AdaLNModulation",
    "SEBlock",
    "SETransformer",
    "TimestepEmbedding",
    "TokenSE",
    "modulate",
    "sinusoidal_embedding",
]
