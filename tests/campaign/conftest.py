"""Shared pieces of the campaign tests: a tiny campaign (10 cases of 30 s in 5 batches) and a real
``dask.distributed.LocalCluster`` bound to 127.0.0.1, closed in a finalizer."""

from __future__ import annotations

import os
import sys
import textwrap
from pathlib import Path

import pytest

TINY = textwrap.dedent("""\
    name = "tiny"
    duration = 30.0
    dt = 0.025
    transient = 5.0
    batch_size = 2

    [[turbines]]
    name = "nrel5mw"

    [[controllers]]
    name = "baseline"
    settings = { zeta = 0.7 }
    grid = { omega_n = [0.4, 0.6] }

    [[winds]]
    type = "ntm"
    speeds = [8.0, 14.0]
    seeds = 2

    [[winds]]
    type = "eog"
    speeds = [12.0]
    t_start = 10.0

    [outputs]
    statistics = ["power", "omega_r", "pitch", "torque_shaft", "tower_x"]
    time_series = "decimated"
    time_series_every = 20

    [[postprocess.dels]]
    signal = "torque_shaft"
    slopes = [3.0, 5.0]

    [postprocess.aep]
    distribution = "rayleigh"
    v_mean = 8.5
    """)


@pytest.fixture(scope="session", autouse=True)
def _shared_compilation_cache(tmp_path_factory: pytest.TempPathFactory):
    """Every process these tests start (local workers, Dask workers, runner subprocesses) shares one JAX
    persistent compilation cache, so only the first of them pays the compile time of the tiny campaign."""
    old = {k: os.environ.get(k) for k in ("JAX_COMPILATION_CACHE_DIR", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS")}
    os.environ["JAX_COMPILATION_CACHE_DIR"] = str(tmp_path_factory.mktemp("jax-cache"))
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0.2"
    yield
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(scope="session")
def tiny_text() -> str:
    """The tiny campaign: 10 cases (2 grid points × (2 speeds × 2 seeds + 1 EOG)) of 30 s in 5 batches."""
    return TINY


@pytest.fixture
def tiny_file(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="module")
def dask_client():
    """A LocalCluster of 2 worker processes (1 thread each) on 127.0.0.1 and its client."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


@pytest.fixture
def runner_env() -> dict[str, str]:
    """Environment of runner subprocesses: this interpreter's path (and the shared compilation cache)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    return env
