"""DESIGN rule 7 as a test: plotting lives in the plotting layer (``windcontrol.plotting`` and ``windcontrol.report``)
— no other library module imports matplotlib, at module level or inside a function."""

from __future__ import annotations

import ast
from pathlib import Path

import windcontrol

_ROOT = Path(windcontrol.__file__).parent
_ALLOWED = ("plotting", "report.py")


def _matplotlib_imports(path: Path) -> list[int]:
    lines = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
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
