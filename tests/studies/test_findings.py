"""The shared findings shape (windcontrol.studies.findings)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from windcontrol.errors import ConfigError
from windcontrol.report import Report
from windcontrol.studies.findings import FINDING_KEYS, add_findings_table, check_findings, finding


def test_finding_shape_and_json_round_trip():
    rows = [finding("a holds", "Doc 1, Fig. 2", "x [m]", "1.0", "x > 0", np.bool_(True)),
            finding("b fails", "Doc 1, Tab. 3", "y [s]", "-2", "y > 0", False, reason="y is negative here"),
            finding("c skipped", "Doc 2, §4", "z", "-", "z exists", "not attempted", reason="needs a rig")]
    back = check_findings(json.loads(json.dumps(rows)))
    assert back == rows
    assert all(set(FINDING_KEYS) <= set(r) for r in back)
    assert back[0]["holds"] is True and "reason" not in back[0]


@pytest.mark.parametrize("kw, match", [
    ({"holds": "maybe"}, "finding.holds"),
    ({"holds": False}, "finding.reason"),
    ({"source": ""}, "finding.source"),
])
def test_finding_refuses_bad_rows(kw, match):
    args = {"claim": "c", "source": "S, Fig. 1", "quantity": "q", "value": "v", "criterion": "k", "holds": True}
    args.update(kw)
    with pytest.raises(ConfigError, match=match):
        finding(**args)


def test_check_findings_names_missing_key():
    with pytest.raises(ConfigError, match=r"findings\[0\].*missing \['source'\]"):
        check_findings([{"claim": "c", "quantity": "q", "value": "v", "criterion": "k", "holds": True}])


def test_report_table(tmp_path):
    rep = Report("t", tmp_path)
    add_findings_table(rep, [finding("b fails", "Doc, Fig. 1", "y", "-2", "y > 0", False, reason="negative")])
    html = rep.render()
    assert "0 hold, 1 do not" in html and "negative" in html and "NO" in html
    assert (tmp_path / "findings.csv").read_text().startswith("claim,source")
