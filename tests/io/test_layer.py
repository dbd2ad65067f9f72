"""The io layer's contract (DESIGN): ``windcontrol.io`` imports only ``errors``, ``models``, ``linear`` and itself
from windcontrol — never simulation, control or design."""

from __future__ import annotations

import ast
from pathlib import Path

import windcontrol

_ALLOWED = {"errors", "models", "linear", "io"}
# the one exception: read_openfast_output returns the shared result container SimResult (sim/result.py, a dataclass
# that imports only errors); nothing of the simulation engine is called
_ALLOWED_MODULES = {"windcontrol.sim.result"}


def _windcontrol_imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("windcontrol."):
            if node.module not in _ALLOWED_MODULES:
                found.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            found |= {a.name.split(".")[1] for a in node.names if a.name.startswith("windcontrol.")}
    return found


def test_io_imports_only_the_layers_below():
    files = sorted((Path(windcontrol.__file__).parent / "io").rglob("*.py"))
    assert len(files) >= 3
    bad = {str(f.name): sorted(_windcontrol_imports(f) - _ALLOWED) for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


def test_the_scan_sees_a_forbidden_import(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from windcontrol.sim import simulate\ndef g():\n    import windcontrol.control.pitch\n")
    assert _windcontrol_imports(f) == {"sim", "control"}
