"""LightningModules wrapping the frozen predictor and the refiners."""
