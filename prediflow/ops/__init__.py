"""Pure tensor operations (no Lightning, no Hydra, no I/O)."""
