"""prediflow: interaction-aware stochastic human motion prediction for human-robot work."""

__version__ = "0.1.0"
