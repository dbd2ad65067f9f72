"""Post-processing: fatigue (rainflow, damage-equivalent loads), energy (Weibull/Rayleigh AEP)."""

from windcontrol.analysis.energy import aep, rayleigh_pdf, weibull_pdf, weibull_scale_from_mean
from windcontrol.analysis.fatigue import Cycles, damage_equivalent_load, lifetime_del, rainflow_cycles

__all__ = ["Cycles", "rainflow_cycles", "damage_equivalent_load", "lifetime_del", "aep", "weibull_pdf",
           "rayleigh_pdf", "weibull_scale_from_mean"]

from windcontrol.analysis.fatigue import damage_equivalent_load as del_  # noqa: E402
from windcontrol.analysis.power_curve import power_curve  # noqa: E402

__all__ += ["del_", "power_curve"]
