"""Skeleton + robot animations (GIF) and snapshot strips (PNG) of predictions."""

from prediflow.viz.animate import animate, snapshot_strip

__all__ = ["animate", "snapshot_strip"]
