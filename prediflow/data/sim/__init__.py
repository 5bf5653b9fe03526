"""``hrc_sim``: a simulated human-robot desktop-disassembly study (see ``docs/hrc_sim.md``)."""

from prediflow.data.sim.study import simulate_study, simulate_trial

# Data version of the simulator (prediflow.data.catalog.source_version): bump it when the trials it
# generates change for the same config (caches and model-file data signatures follow).
SOURCE_VERSION = 1

__all__ = ["SOURCE_VERSION", "simulate_study", "simulate_trial"]
