"""Neural networks: shared building blocks (``nn``), coarse predictors and refiners."""
