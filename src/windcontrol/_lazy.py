"""Packages that import their names on first use (PEP 562): one ``__getattr__``/``__dir__`` pair for the facades
of ``windcontrol.control``, ``windcontrol.linear`` and ``windcontrol.tuning``, whose submodules bring SciPy,
python-control or the simulator that a command-line start must not pay for until it uses them.

Private (no public API); it sits in the bottom layer with ``errors`` and imports nothing of the package.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable, Mapping
from typing import Any


def lazy_names(package: str, where: Mapping[str, str]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of ``package``.

    ``where`` maps each lazily loaded name to the submodule (of ``package``) that defines it; any other name that is
    a submodule is imported as the module. A value is stored in the package on first use, so later look-ups do not
    come back here. Use as ``__getattr__, __dir__ = lazy_names(__name__, _WHERE)``.
    """

    def __getattr__(name: str) -> Any:  # noqa: N807 -- the module hook's name
        if name in where:
            value = getattr(importlib.import_module(f"{package}.{where[name]}"), name)
        elif not name.startswith("__") and importlib.util.find_spec(f"{package}.{name}") is not None:
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:  # noqa: N807 -- the module hook's name
        mod = sys.modules[package]
        return sorted(set(vars(mod)) | set(getattr(mod, "__all__", ())))

    return __getattr__, __dir__
