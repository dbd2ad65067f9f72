"""Real files no one here wrote: the ``rosco`` and ``pcrunch`` wheels (installed with --no-deps by the test set-up),
located with ``importlib.util.find_spec`` (the packages themselves are never imported)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest


def _package_dir(name: str) -> Path:
    spec = importlib.util.find_spec(name)
    assert spec is not None and spec.submodule_search_locations, f"{name} is installed by the test set-up"
    return Path(next(iter(spec.submodule_search_locations)))


@pytest.fixture(scope="session")
def test_cases() -> Path:
    """ROSCO's ``Examples/Test_Cases`` (OpenFAST decks, DISCON.IN, Cp_Ct_Cq, .lin files, wind files)."""
    return _package_dir("Examples") / "Test_Cases"


@pytest.fixture(scope="session")
def pcrunch_data() -> Path:
    """pCrunch's ``test/data`` (real FAST/OpenFAST outputs of the NREL 5-MW)."""
    return _package_dir("pCrunch") / "test" / "data"


@pytest.fixture(scope="session")
def umaine_lin(test_cases: Path) -> Path:
    return test_cases / "IEA-15-240-RWT" / "IEA-15-240-RWT-UMaineSemi" / "linearizations"
