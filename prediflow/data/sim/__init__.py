"""``hrc_sim``: a simulated human-robot desktop-disassembly study (see ``docs/hrc_sim.md``)."""

from prediflow.data.sim.study import simulate_study, simulate_trial

# Modules that read or draw trials but take no part in generating them: the data cache key
# (prediflow.data.catalog.code_digest) does not hash them.
ANALYSIS_MODULES = ("probe.py", "render.py", "validate.py")

__all__ = ["ANALYSIS_MODULES", "simulate_study", "simulate_trial"]
