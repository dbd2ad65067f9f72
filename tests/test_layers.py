"""The layer contract of DESIGN.md as tests, by parsing every import of the installed package (module-level and
function-local alike, since the upward ones hide inside functions).

1. The layers (DESIGN "Layers"): a module imports only from its own layer and the layers below it. The few
   exceptions are listed in ``_EXEMPT``, each with its reason; an exemption no import needs any more fails the test,
   so the list only shrinks.
2. DESIGN rule 7: plotting lives in the plotting layer (``windcontrol.plotting`` and ``windcontrol.report``) — no
   other library module imports matplotlib.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

import windcontrol

_ROOT = Path(windcontrol.__file__).parent
_ALLOWED = ("plotting", "report.py")

#: DESIGN.md's layers, bottom to top (the first component of a module's name below ``windcontrol``; the CLI layer
#: holds cli.py and the modules beside it that serve only the command line).
_LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "_lazy"),
    ("models",),
    ("io",),
    ("data",),
    ("linear",),
    ("ident",),
    ("estimation",),
    ("control",),
    ("sim",),
    ("analysis",),
    ("tuning",),
    ("studies",),
    ("campaign",),
    ("emulator",),
    ("plotting", "report", "cli", "cli_output", "openfast_cli", "identify_cli", "campaign_cli", "emulator_cli"),
)

#: (importing module or package, imported module or package) -> why the upward import is accepted. Names are
#: dotted prefixes: "windcontrol.studies" covers every module of the package.
_EXEMPT: dict[tuple[str, str], str] = {
    ("windcontrol", "windcontrol.models.turbine"):
        "the package's lazy facade: `windcontrol.load_turbine` is imported on first use, never at import time",
    ("windcontrol.io.linearization", "windcontrol.linear.statespace"):
        "io turns OpenFAST .lin files into the StateSpace object (DESIGN: io makes windcontrol objects of other "
        "tools' files); tests/io/test_layer.py states the io contract with linear allowed",
    ("windcontrol.io.outputs", "windcontrol.sim.result"):
        "read_openfast_output returns the shared result container SimResult (a dataclass; no simulation runs)",
    ("windcontrol.studies.emulator_validation", "windcontrol.emulator"):
        "the emulator-validation study runs the emulator's loop against the virtual rig (emulator/ imports only "
        "errors and models, so DESIGN could list it below studies)",
    ("windcontrol.studies", "windcontrol.plotting"):
        "studies write their reports through the plotting layer (plotting/ imports only errors, ident and linear; "
        "sim.result only for a type annotation)",
    ("windcontrol.studies", "windcontrol.report"):
        "studies write their reports (report.py imports only errors)",
    ("windcontrol.campaign", "windcontrol.plotting"):
        "a campaign writes its report through the plotting layer",
    ("windcontrol.campaign", "windcontrol.report"):
        "a campaign writes its report",
}


@functools.cache
def _tree(path: Path) -> ast.Module:
    """The parsed file (each file is parsed once for all the tests here)."""
    return ast.parse(path.read_text(), str(path))


def _module_name(path: Path, root: Path, package: str) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = [package, *rel.parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def _imported_modules(path: Path, root: Path, package: str) -> list[tuple[int, str]]:
    """(line, module) of every import of ``package`` in ``path``, at any depth (functions, classes, branches);
    relative imports resolved; ``from package import name`` names the submodule where ``name`` is one."""
    here = _module_name(path, root, package)
    base_parts = here.split(".") if _is_package(path) else here.split(".")[:-1]
    found = []
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == package]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = base_parts[: len(base_parts) - (node.level - 1)]
                mod = ".".join(parts + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != package:
                continue
            sub = root.joinpath(*mod.split(".")[1:])
            for a in node.names:
                if (sub / a.name).is_dir() or (sub / f"{a.name}.py").is_file():
                    found.append((node.lineno, f"{mod}.{a.name}"))
                else:
                    found.append((node.lineno, mod))
    return found


def _layer(module: str) -> int | None:
    """Index of ``module``'s layer in ``_LAYERS``; None for the package itself (importable from anywhere: it only
    sets float64 and re-exports errors)."""
    parts = module.split(".")
    if len(parts) == 1:
        return None
    for i, names in enumerate(_LAYERS):
        if parts[1] in names:
            return i
    raise AssertionError(f"{module}: expected a module in one of DESIGN's layers {_LAYERS}, found "
                         f"{parts[1]!r} in none (place it in _LAYERS and in DESIGN.md)")


def _covers(prefix: str, module: str) -> bool:
    """``module`` is ``prefix`` or inside it (the bare package name stands for its ``__init__`` only)."""
    return module == prefix or ("." in prefix and module.startswith(prefix + "."))


def _upward_imports(root: Path, package: str, exempt: dict[tuple[str, str], str]
                    ) -> tuple[list[str], set[tuple[str, str]]]:
    """The upward imports not exempted (``"path:line importer -> imported"``) and the exemptions that were used."""
    offenders, used = [], set()
    for path in sorted(root.rglob("*.py")):
        src = _module_name(path, root, package)
        src_layer = 0 if src == package else _layer(src)  # the package's __init__ sits with errors
        for line, target in _imported_modules(path, root, package):
            t_layer = _layer(target)
            if t_layer is None or t_layer <= src_layer:
                continue
            keys = [k for k in exempt if _covers(k[0], src) and _covers(k[1], target)]
            if keys:
                used |= set(keys)
            else:
                offenders.append(f"{path.relative_to(root)}:{line} {src} -> {target}")
    return list(dict.fromkeys(offenders)), used  # one line per imported module, not per imported name


def test_modules_import_only_their_layer_and_below():
    offenders, used = _upward_imports(_ROOT, "windcontrol", _EXEMPT)
    assert offenders == [], "upward imports (DESIGN layers): " + "\n".join(offenders)
    stale = sorted(set(_EXEMPT) - used)
    assert stale == [], f"exemptions no import needs any more (remove them from _EXEMPT): {stale}"


def test_layer_scan_finds_upward_imports(tmp_path):
    """The scanner itself, on a small package: upward imports at module level, inside functions, relative and
    ``from pkg import submodule`` forms are found; imports of the same or lower layers and of the package itself
    are not; an exemption covers exactly its prefix pair."""
    pkg = tmp_path / "windcontrol"
    for d in ("models", "control", "sim"):
        (pkg / d).mkdir(parents=True)
        (pkg / d / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "errors.py").write_text("")
    (pkg / "sim" / "core.py").write_text("")
    (pkg / "models" / "m.py").write_text(
        "import windcontrol\nfrom windcontrol import errors\nfrom windcontrol.models import m\n"
        "def f():\n    from windcontrol.sim.core import x\n    import windcontrol.control\n"
        "    from windcontrol import sim\n    from ..sim import core\n")
    (pkg / "control" / "c.py").write_text("from windcontrol.models.m import f\nfrom . import c\n")
    offenders, used = _upward_imports(pkg, "windcontrol", {})
    assert offenders == ["models/m.py:5 windcontrol.models.m -> windcontrol.sim.core",
                         "models/m.py:6 windcontrol.models.m -> windcontrol.control",
                         "models/m.py:7 windcontrol.models.m -> windcontrol.sim",
                         "models/m.py:8 windcontrol.models.m -> windcontrol.sim.core"], offenders
    ex = {("windcontrol.models.m", "windcontrol.sim"): "test", ("windcontrol.models.x", "windcontrol.control"): "-"}
    offenders, used = _upward_imports(pkg, "windcontrol", ex)
    assert offenders == ["models/m.py:6 windcontrol.models.m -> windcontrol.control"]
    assert used == {("windcontrol.models.m", "windcontrol.sim")}
    (pkg / "stray.py").write_text("")
    with pytest.raises(AssertionError, match="'stray' in none"):
        _upward_imports(pkg, "windcontrol", {})


def test_every_exemption_has_a_reason():
    assert all(isinstance(r, str) and len(r) > 10 for r in _EXEMPT.values())
    for src, dst in _EXEMPT:  # each names an upward pair, so it is an exemption and not a no-op
        src_layer = 0 if src == "windcontrol" else _layer(src)
        assert _layer(dst) is not None and _layer(dst) > src_layer, (src, dst)


def _matplotlib_imports(path: Path) -> list[int]:
    lines = []
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "matplotlib" for a in node.names):
            lines.append(node.lineno)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "matplotlib":
            lines.append(node.lineno)
    return lines


def test_only_the_plotting_layer_imports_matplotlib():
    offenders = []
    for path in sorted(_ROOT.rglob("*.py")):
        rel = path.relative_to(_ROOT)
        if rel.parts[0] in _ALLOWED:
            continue
        offenders += [f"{rel}:{n}" for n in _matplotlib_imports(path)]
    assert offenders == [], offenders


def test_the_scan_sees_imports(tmp_path):
    """The scanner itself: it finds plain, dotted, from- and function-local imports (so the test above can fail)."""
    f = tmp_path / "m.py"
    f.write_text("import os\nimport matplotlib.pyplot as plt\ndef g():\n    from matplotlib import ticker\n"
                 "    import matplotlib\n")
    assert _matplotlib_imports(f) == [2, 4, 5]
    assert len(list(_ROOT.rglob("*.py"))) > 50  # it walks the installed package


_DRIVERS = ("simulate", "simulate_batch", "simulate_stepping")
#: Where the simulator's drivers may be called by name: the simulator itself and the Scenario (issue 25 item 3: the
#: CLI, the campaigns, the studies and the tuning procedures build their runs as a Scenario, one way).
_DRIVER_USERS = ("windcontrol.sim", "windcontrol.tuning.scenario")


def _driver_uses(path: Path) -> list[int]:
    """Lines importing a driver from ``windcontrol.sim`` (or its modules), or naming ``sim.simulate*`` (an
    identified model's own ``simulate`` method is not the simulator's)."""
    lines = []
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("windcontrol.sim"):
            lines += [node.lineno for a in node.names if a.name in _DRIVERS]
        elif isinstance(node, ast.Attribute) and node.attr in _DRIVERS and isinstance(node.value, ast.Name) \
                and node.value.id == "sim":
            lines.append(node.lineno)
    return lines


def test_runs_are_built_as_scenarios():
    offenders = []
    for path in sorted(_ROOT.rglob("*.py")):
        mod = _module_name(path, _ROOT, "windcontrol")
        if any(_covers(u, mod) for u in _DRIVER_USERS):
            continue
        offenders += [f"{path.relative_to(_ROOT)}:{n}" for n in _driver_uses(path)]
    assert offenders == [], "direct simulator calls (build a windcontrol.tuning.scenario.Scenario): " + str(offenders)


def test_the_driver_scan_sees_calls(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from windcontrol.sim import ActuatorLimits, simulate\nfrom windcontrol import sim\n"
                 "def g():\n    from windcontrol.sim.batch import simulate_batch\n    return sim.simulate_stepping\n"
                 "def h(model):\n    return model.simulate(1)\n")
    assert _driver_uses(f) == [1, 4, 5]
