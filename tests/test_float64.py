"""Float64 is enabled once, by ``import windcontrol``, whichever of windcontrol and JAX is imported first — and
without importing JAX itself, so that the e-stop CLI starts fast. Each case runs in a fresh interpreter (this test
process has long since imported both)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _run(code: str, **env: str) -> str:
    e = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    e.update(env)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=e)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


@pytest.mark.parametrize("order", ["import windcontrol; import jax", "import jax; import windcontrol"])
def test_float64_whichever_is_imported_first(order):
    out = _run(f"{order}; import jax.numpy as jnp; print(jnp.ones(1).dtype, jnp.asarray(0.1).dtype)")
    assert out == "float64 float64"


def test_float64_even_when_the_environment_asks_for_float32():
    out = _run("import windcontrol, jax.numpy as jnp; print(jnp.ones(1).dtype)", JAX_ENABLE_X64="0")
    assert out == "float64"


def test_without_windcontrol_jax_stays_float32():
    """The control case: the mechanism above is what makes it float64 (JAX's own default is float32)."""
    assert _run("import jax.numpy as jnp; print(jnp.ones(1).dtype)") == "float32"


def test_the_estop_path_does_not_import_jax():
    out = _run("import sys, windcontrol, windcontrol.cli, windcontrol.emulator.session, windcontrol.emulator; "
               "print('jax' in sys.modules)")
    assert out == "False"
