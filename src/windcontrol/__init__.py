"""windcontrol — model, identify, estimate and control variable-speed wind-turbine drive systems.

Float64 is enabled here, once, for the whole package: design maths never runs in float32. Without importing JAX:
if JAX is already imported its flag is set now, otherwise ``JAX_ENABLE_X64=1`` is put in the environment, which JAX
reads when it is first imported (by any module, and in child processes). So ``import windcontrol`` stays cheap
(the e-stop CLI starts without JAX) and every array JAX makes afterwards is float64 by default.

Start-up, the same way (environment defaults JAX reads when it is first imported; a value the user set wins):

* JAX's persistent compilation cache in ``$WINDCONTROL_CACHE_DIR`` (default ``$XDG_CACHE_HOME/windcontrol``, else
  ``~/.cache/windcontrol``; ``WINDCONTROL_CACHE_DIR=off`` disables it), every compilation cached, so a second
  process skips XLA compilation of the loops it already compiled once (``cache_dir()`` says where).
* CPU computations run inline in the calling thread (``JAX_CPU_ENABLE_ASYNC_DISPATCH=0``): the stepping driver makes
  one small call per controller step and reads its result at once, so the hand-off to a dispatch thread was pure
  overhead (≈ 2× the steps per CPU-second, BENCHMARKS.md); large jitted runs are unaffected. JAX (0.10) does not
  read this option from the environment, so a one-shot import hook sets it (``jax.config.update``, from the
  environment value, the user's if set) right after ``jax`` is first imported, before any computation.
"""

from __future__ import annotations

import os
import sys
from typing import Any


def cache_dir() -> str | None:
    """The folder of the persistent compilation cache, or None when ``WINDCONTROL_CACHE_DIR=off``."""
    env = os.environ.get("WINDCONTROL_CACHE_DIR", "").strip()
    if env.lower() == "off":
        return None
    if env:
        return env
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "windcontrol")


def _jax_defaults() -> dict[str, Any]:
    """JAX options (environment names) and their values, the user's own settings left out."""
    out: dict[str, Any] = {"JAX_CPU_ENABLE_ASYNC_DISPATCH": False}
    folder = cache_dir()
    if folder is not None:
        out.update({"JAX_COMPILATION_CACHE_DIR": folder, "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": 0.0,
                    "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": 0})
    return {k: v for k, v in out.items() if k not in os.environ}


# JAX options that JAX does not read from the environment itself (its "flags"): set from it by jax.config.update
_UNREAD_BY_JAX = ("JAX_CPU_ENABLE_ASYNC_DISPATCH",)


def _set_unread_options(jax_module: Any) -> None:
    """Apply the environment values of :data:`_UNREAD_BY_JAX` to an imported ``jax`` (booleans)."""
    for name in _UNREAD_BY_JAX:
        val = os.environ.get(name)
        if val is None:
            continue
        try:
            jax_module.config.update(name.lower(), val.strip().lower() in ("1", "true", "yes", "on"))
        except (AttributeError, ValueError) as exc:  # a JAX without the option
            import logging

            logging.getLogger(__name__).debug("JAX option %s not set: %s", name, exc)


class _AfterJaxImport:
    """One-shot import hook (``sys.meta_path``): finds ``jax`` with the other finders and, once its module has run,
    applies :func:`_set_unread_options` (before any computation, so the CPU client is created with them)."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname != "jax":
            return None
        import importlib.util

        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = importlib.util.find_spec(fullname)
        loader = getattr(spec, "loader", None)
        run = getattr(loader, "exec_module", None)
        if run is None:
            return spec

        def exec_module(module: Any) -> None:
            run(module)
            _set_unread_options(module)

        loader.exec_module = exec_module  # this loader object serves the jax package only
        return spec


if "jax" in sys.modules:  # already imported: set its options directly (before its first computation they apply)
    _jax = sys.modules["jax"]
    _jax.config.update("jax_enable_x64", True)
    for _k, _v in _jax_defaults().items():
        try:
            _jax.config.update(_k.lower(), _v)
        except (AttributeError, ValueError) as _exc:  # an older JAX without the option
            import logging

            logging.getLogger(__name__).debug("JAX option %s not set: %s", _k, _exc)
else:
    for _k, _v in _jax_defaults().items():
        os.environ[_k] = str(int(_v)) if isinstance(_v, bool) else str(_v)
    os.environ["JAX_ENABLE_X64"] = "1"
    sys.meta_path.insert(0, _AfterJaxImport())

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
    "cache_dir",
    "load_turbine",
    "list_turbines",
]


def __getattr__(name: str):
    # Lazy so that `import windcontrol` stays cheap and sub-packages can import errors freely.
    if name in ("load_turbine", "list_turbines"):
        from windcontrol.models import turbine

        return getattr(turbine, name)
    raise AttributeError(f"module 'windcontrol' has no attribute {name!r}")
