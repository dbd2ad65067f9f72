"""The lazy facades' one helper (windcontrol._lazy): a name is imported from its submodule on first use and stored,
another submodule name gives the module, anything else is an AttributeError naming the package and the name."""

from __future__ import annotations

import sys

import pytest


@pytest.fixture
def pkg(tmp_path, monkeypatch):
    root = tmp_path / "lazypkg"
    root.mkdir()
    (root / "__init__.py").write_text("from windcontrol._lazy import lazy_names\n__all__ = ['f']\n"
                                      "__getattr__, __dir__ = lazy_names(__name__, {'f': 'heavy'})\n")
    (root / "heavy.py").write_text("def f():\n    return 42\n")
    (root / "other.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield __import__("lazypkg")
    for name in [m for m in sys.modules if m.split(".")[0] == "lazypkg"]:
        del sys.modules[name]


def test_names_load_on_first_use_and_are_kept(pkg):
    assert "lazypkg.heavy" not in sys.modules
    assert "f" in dir(pkg)
    assert pkg.f() == 42 and "lazypkg.heavy" in sys.modules
    assert "f" in vars(pkg)  # stored: later look-ups do not call __getattr__
    assert pkg.other.X == 1
    with pytest.raises(AttributeError, match=r"module 'lazypkg' has no attribute 'nope'"):
        pkg.nope  # noqa: B018
    with pytest.raises(AttributeError):
        pkg.__wrapped__  # noqa: B018 -- dunder probes (inspect, doctest) are not submodule look-ups


def test_the_package_facades_use_it():
    import windcontrol.control
    import windcontrol.linear
    import windcontrol.tuning

    for mod in (windcontrol.control, windcontrol.linear, windcontrol.tuning):
        assert mod.__getattr__.__module__ == "windcontrol._lazy", mod.__name__
