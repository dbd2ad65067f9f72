"""The explicit-state controller shape shared by the simulator, the batch driver and the emulator.

A discrete controller is a hashable object (identity hash) carrying its static structure, plus a parameter
pytree passed separately so it can be batched (``vmap``) or differentiated::

    state = ctrl.init(params)
    state, command = ctrl.step(params, state, measurement, t)

``measurement`` is a vector of the plant outputs named in ``ctrl.measurement_names`` (after the sensor
models), ``command`` a vector of the plant inputs named in ``ctrl.command_names``; ``ctrl.dt`` is the
sample time [s]. No hidden mutation: the same object runs inside ``lax.scan``, under ``vmap``, step by step
in real time, and can be checkpointed and replayed.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import jax

__all__ = ["DiscreteController"]


@runtime_checkable
class DiscreteController(Protocol):
    """Protocol of an explicit-state discrete controller (see module docstring)."""

    dt: float
    measurement_names: tuple[str, ...]
    command_names: tuple[str, ...]
    params: Any

    def init(self, params: Any) -> Any:
        """Initial controller state (a pytree of arrays)."""
        ...

    def step(self, params: Any, state: Any, measurement: jax.Array, t: jax.Array) -> tuple[Any, jax.Array]:
        """Advance one sample: returns the new state and the command vector."""
        ...
