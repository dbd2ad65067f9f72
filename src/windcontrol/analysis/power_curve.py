"""Steady power curves per operating strategy (SPEC §4.1): constant tip-speed ratio (variable speed) and constant
rotor speed, both pitch-limited to rated power above rated.

* ``"constant_tsr"`` — the operating schedule of :func:`windcontrol.linear.operating.operating_schedule`
  (region 1½ minimum speed, region 2 λ_opt, region 2½ rated speed, region 3 rated power).
* ``"constant_speed"`` — rotor speed fixed at ``omega`` (default rated), fine pitch while the power is below rated,
  above it the pitch that holds rated power.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import ConfigError

__all__ = ["power_curve"]


def power_curve(turbine: Any, winds: Any, strategy: str = "constant_tsr", omega: float | None = None) -> np.ndarray:
    """Electrical power [W] at each mean wind [m/s] for an operating strategy (module docstring).

    Raises
    ------
    ConfigError   unknown strategy, winds outside cut-in/cut-out (names the wind speed)
    """
    from windcontrol.linear.operating import check_winds, operating_schedule
    from windcontrol.models import aero

    v = check_winds(turbine, winds)
    if strategy == "constant_tsr":
        return operating_schedule(turbine, v).power
    if strategy != "constant_speed":
        raise ConfigError(f"strategy: expected 'constant_tsr' or 'constant_speed', found {strategy!r}")
    tp, op = turbine.params, turbine.operation
    w = op.rated_rotor_speed if omega is None else float(omega)
    if not w > 0:
        raise ConfigError(f"omega: expected a positive rotor speed [rad/s], found {omega!r}")
    eta = tp.gen_efficiency
    pa = np.asarray(jax.vmap(lambda vv: aero.power_aero(tp.cp_model, w, vv, tp.pitch_fine, tp.radius, tp.rho))(
        jnp.asarray(v)))
    return np.clip(pa * eta, 0.0, op.rated_power)
