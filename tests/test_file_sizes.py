"""DESIGN's size rule as a test (issue 25 item 6): no source file of the package, its tests or its benchmarks is over
800 lines. The files still over it are listed in ``_OVER`` with their reason; an entry whose file is back under
the limit fails the test, so the list only shrinks."""

from __future__ import annotations

from pathlib import Path

import windcontrol

_LIMIT = 800
_PACKAGE = Path(windcontrol.__file__).parent
_REPO = _PACKAGE.parent.parent  # src/windcontrol -> the repository (an editable install)

#: path relative to the repository -> why it is still over the limit
_OVER: dict[str, str] = {}


def _too_long(root: Path, files: list[Path]) -> dict[str, int]:
    counts = {str(f.relative_to(root)): len(f.read_text().splitlines()) for f in files}
    return {p: n for p, n in counts.items() if n > _LIMIT}


def _sources() -> list[Path]:
    return sorted(p for d in ("src", "tests", "benchmarks") for p in (_REPO / d).rglob("*.py"))


def test_no_source_file_over_800_lines():
    files = _sources()
    assert len(files) > 100 and any(f.name == "cli.py" for f in files)  # it walks the repository's sources
    over = _too_long(_REPO, files)
    assert sorted(set(over) - set(_OVER)) == [], f"files over {_LIMIT} lines (split them): {over}"
    stale = sorted(set(_OVER) - set(over))
    assert stale == [], f"files back under {_LIMIT} lines (remove them from _OVER): {stale}"


def test_the_count_sees_a_long_file(tmp_path):
    """The counter itself: a file of 801 lines is over, one of 800 is not."""
    (tmp_path / "long.py").write_text("x = 1\n" * 801)
    (tmp_path / "ok.py").write_text("x = 1\n" * 800)
    assert _too_long(tmp_path, sorted(tmp_path.glob("*.py"))) == {"long.py": 801}
