"""``hrc_sim``: a simulated human-robot desktop-disassembly study (see ``docs/hrc_sim.md``)."""

from prediflow.data.sim.study import simulate_study, simulate_trial

__all__ = ["simulate_study", "simulate_trial"]
