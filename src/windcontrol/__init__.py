"""windcontrol — model, identify, estimate and control variable-speed wind-turbine drive systems.

Float64 is enabled here, once, for the whole package: design maths never runs in float32. Without importing JAX:
if JAX is already imported its flag is set now, otherwise ``JAX_ENABLE_X64=1`` is put in the environment, which JAX
reads when it is first imported (by any module, and in child processes). So ``import windcontrol`` stays cheap
(the e-stop CLI starts without JAX) and every array JAX makes afterwards is float64 by default.
"""

from __future__ import annotations

import os
import sys

if "jax" in sys.modules:
    sys.modules["jax"].config.update("jax_enable_x64", True)
else:
    os.environ["JAX_ENABLE_X64"] = "1"

from windcontrol.errors import (  # noqa: E402
    ConfigError,
    DataError,
    DesignError,
    IdentificationError,
    SimulationError,
    WindControlError,
)

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "DataError",
    "DesignError",
    "IdentificationError",
    "SimulationError",
    "WindControlError",
    "__version__",
    "load_turbine",
    "list_turbines",
]


def __getattr__(name: str):
    # Lazy so that `import windcontrol` stays cheap and sub-packages can import errors freely.
    if name in ("load_turbine", "list_turbines"):
        from windcontrol.models import turbine

        return getattr(turbine, name)
    raise AttributeError(f"module 'windcontrol' has no attribute {name!r}")
