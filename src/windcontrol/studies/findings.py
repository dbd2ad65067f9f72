"""One shape for every study's findings table: the source's claims judged on the study's own numbers.

Every study's ``results.json`` holds ``findings``: a list of ``{claim, source, quantity, value, criterion, holds}``
(plus ``reason`` where a claim does not hold or was not attempted). ``holds`` is ``True``, ``False`` or
``"not attempted"``. A claim that does not hold stays in the table with its numbers and a one-line reason.
The HTML report shows the same rows near its top (:func:`add_findings_table`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

from windcontrol.errors import ConfigError

__all__ = ["Finding", "FINDING_KEYS", "NOT_ATTEMPTED", "finding", "check_findings", "findings_rows",
           "add_findings_table"]

NOT_ATTEMPTED: Literal["not attempted"] = "not attempted"
FINDING_KEYS = ("claim", "source", "quantity", "value", "criterion", "holds")

Holds = bool | Literal["not attempted"]


@dataclass(frozen=True)
class Finding:
    """One source claim tested by a study.

    Parameters
    ----------
    claim : str       the source's claim, in one sentence
    source : str      document and figure/table/section, e.g. ``"Novak 1995, Fig. 15"``
    quantity : str    what is compared (with units)
    value : str       the study's numbers
    criterion : str   the inequality the numbers must meet for the claim to hold
    holds : bool or "not attempted"
    reason : str      one line; required when ``holds`` is not ``True``
    """

    claim: str
    source: str
    quantity: str
    value: str
    criterion: str
    holds: Holds
    reason: str = ""

    def __post_init__(self) -> None:
        for name in ("claim", "source", "quantity", "value", "criterion"):
            v = getattr(self, name)
            if not isinstance(v, str) or not v.strip():
                raise ConfigError(f"finding.{name}: expected a non-empty string, found {v!r}")
        if not (self.holds is True or self.holds is False or self.holds == NOT_ATTEMPTED):
            raise ConfigError(f"finding.holds: expected true, false or {NOT_ATTEMPTED!r}, found {self.holds!r}")
        if self.holds is not True and not self.reason.strip():
            raise ConfigError(f"finding.reason: a claim that does not hold needs a one-line reason "
                              f"(claim {self.claim!r})")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        if not d["reason"]:
            del d["reason"]
        return d


def finding(claim: str, source: str, quantity: str, value: str, criterion: str, holds: Any,
            reason: str = "") -> dict[str, Any]:
    """Build one findings row (a dict of :data:`FINDING_KEYS`, plus ``reason``); numpy booleans become ``bool``."""
    h = holds if isinstance(holds, str) else bool(holds)
    return Finding(claim, source, quantity, value, criterion, h, reason).to_dict()


def check_findings(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Validate a findings list read back from ``results.json`` (every key, the ``holds`` values); returns it as
    plain dicts. Raises ConfigError naming the row and the field."""
    out = []
    for i, r in enumerate(rows):
        missing = [k for k in FINDING_KEYS if k not in r]
        if missing:
            raise ConfigError(f"findings[{i}]: expected keys {list(FINDING_KEYS)}, missing {missing}")
        try:
            out.append(Finding(**{k: r[k] for k in FINDING_KEYS}, reason=str(r.get("reason", ""))).to_dict())
        except ConfigError as exc:
            raise ConfigError(f"findings[{i}]: {exc}") from exc
    return out


def findings_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The rows as the report shows them: ``holds`` as yes / NO / not attempted, the reason beside it."""
    out = []
    for r in rows:
        h = r["holds"]
        out.append({"claim": r["claim"], "source": r["source"], "quantity": r["quantity"], "value": r["value"],
                    "criterion": r["criterion"], "holds": "yes" if h is True else "NO" if h is False else str(h),
                    "reason": r.get("reason", "")})
    return out


def add_findings_table(report: Any, rows: Iterable[Mapping[str, Any]], csv_name: str = "findings.csv") -> None:
    """Add the findings table (heading, a one-line count and the table, also written as CSV) to a
    :class:`windcontrol.report.Report`. Call it right after the report's opening text."""
    rows = check_findings(rows)
    n_no = sum(r["holds"] is False for r in rows)
    n_na = sum(r["holds"] == NOT_ATTEMPTED for r in rows)
    report.heading("Findings: the source's claims on this study's numbers")
    report.text(f"{len(rows)} claims tested: {len(rows) - n_no - n_na} hold, {n_no} do not, {n_na} not attempted. "
                "A claim that does not hold stays in the table with its numbers and the reason.")
    report.table(findings_rows(rows), "Findings", csv_name)
