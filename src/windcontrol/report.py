"""Self-contained HTML reports: sections of text, tables and figures (PNG embedded as base64).

Figures are also written next to the report as PNG files; tables can be written as CSV. Nothing here
computes: studies hand over finished numbers and matplotlib figures.
"""

from __future__ import annotations

import base64
import html
import io
import os
import platform
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["Report", "software_versions", "writable_folder"]


def writable_folder(out: str | Path, field_name: str = "out") -> Path:
    """Create ``out`` if needed and check it can be written (a probe file), or raise ConfigError naming
    ``field_name`` — before a long study starts, not after."""
    from windcontrol.errors import ConfigError

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"{field_name}: expected a writable folder, found {out} ({exc.strerror})") from exc
    return out


def writable_file(path: str | Path, field_name: str = "out") -> Path:
    """Check that a file can be written at ``path`` before a run starts: its folder is created if missing, and it
    must not be a folder itself nor lie under a file. Raises ConfigError naming ``field_name``."""
    from windcontrol.errors import ConfigError

    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{field_name}: expected a file name, found the folder {path}")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(f"{field_name}: expected a path under folders, found {path} under the file "
                                  f"{parent}")
            break
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        probe = path.parent / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"{field_name}: expected a writable folder for {path.name}, found {path.parent} "
                          f"({exc.strerror})") from exc
    return path


def software_versions() -> dict[str, str]:
    """Versions of Python and the packages a result depends on."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("windcontrol", "jax", "jaxlib", "numpy", "scipy", "control", "pandas", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


@dataclass
class _Block:
    kind: str
    payload: Any


@dataclass
class Report:
    """An HTML report under construction.

    Parameters
    ----------
    title : str
    folder : Path   where the report and its PNG/CSV files are written
    """

    title: str
    folder: Path
    blocks: list[_Block] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)

    def heading(self, text: str) -> None:
        self.blocks.append(_Block("h2", text))

    def text(self, text: str) -> None:
        self.blocks.append(_Block("p", text))

    def table(self, rows: list[dict[str, Any]], caption: str = "", csv_name: str | None = None,
              float_format: str = "{:.4g}") -> None:
        """Add a table from a list of row dicts (same keys); optionally also write it as CSV."""
        if csv_name and rows:
            import pandas as pd

            pd.DataFrame(rows).to_csv(self.folder / csv_name, index=False)
        self.blocks.append(_Block("table", (rows, caption, float_format)))

    def figure(self, fig: Any, name: str, caption: str = "") -> None:
        """Embed a matplotlib figure (and write ``name``.png); the figure is closed afterwards."""
        import matplotlib.pyplot as plt

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
        data = buf.getvalue()
        (self.folder / f"{name}.png").write_bytes(data)
        plt.close(fig)
        self.figures.append(name)
        self.blocks.append(_Block("figure", (base64.b64encode(data).decode("ascii"), name, caption)))

    def settings(self, settings: dict[str, Any]) -> None:
        """Settings and seeds block (rendered as a two-column table)."""
        self.blocks.append(_Block("settings", settings))

    def render(self) -> str:
        parts = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
                 f"<title>{html.escape(self.title)}</title>",
                 "<style>body{font-family:sans-serif;max-width:1000px;margin:2em auto;line-height:1.4}"
                 "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 8px;"
                 "text-align:right}th{background:#eee}figure{margin:1em 0}img{max-width:100%}"
                 "caption,figcaption{font-size:90%;color:#444;text-align:left}</style></head><body>",
                 f"<h1>{html.escape(self.title)}</h1>",
                 f"<p>Generated {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')} by windcontrol.</p>"]
        for b in self.blocks:
            if b.kind == "h2":
                parts.append(f"<h2>{html.escape(b.payload)}</h2>")
            elif b.kind == "p":
                parts.append(f"<p>{html.escape(b.payload)}</p>")
            elif b.kind == "table":
                rows, caption, ff = b.payload
                parts.append(_table_html(rows, caption, ff))
            elif b.kind == "figure":
                data, name, caption = b.payload
                parts.append(f"<figure id=\"fig-{html.escape(name)}\"><img alt=\"{html.escape(name)}\" "
                             f"src=\"data:image/png;base64,{data}\"><figcaption>{html.escape(caption)}"
                             "</figcaption></figure>")
            elif b.kind == "settings":
                rows = [{"setting": k, "value": v} for k, v in b.payload.items()]
                parts.append(_table_html(rows, "Settings and seeds", "{}"))
        rows = [{"package": k, "version": v} for k, v in software_versions().items()]
        parts.append("<h2>Software versions</h2>" + _table_html(rows, "", "{}"))
        parts.append("</body></html>")
        return "\n".join(parts)

    def write(self, name: str = "report.html") -> Path:
        """Write the HTML file atomically (temporary file, then rename) and return its path."""
        path = self.folder / name
        tmp = path.with_suffix(".html.tmp")
        tmp.write_text(self.render(), encoding="utf-8")
        tmp.replace(path)
        return path


def _fmt(v: Any, ff: str) -> str:
    if isinstance(v, float):
        return ff.format(v)
    return html.escape(str(v))


def _table_html(rows: list[dict[str, Any]], caption: str, ff: str) -> str:
    if not rows:
        return "<p>(no rows)</p>"
    cols = list(rows[0].keys())
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(r.get(c, ''), ff)}</td>" for c in cols) + "</tr>" for r in rows)
    cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    return f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
