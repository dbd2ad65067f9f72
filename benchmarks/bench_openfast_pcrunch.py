"""pCrunch's DELs of pCrunch's own DLC 1.1 runs — run with the throw-away venv's python (/tmp/venv-pcrunch), never
windcontrol's. Prints one JSON object {file: {channel_m: DEL [N m]}} (pCrunch reader, fatpack rainflow, 100 bins)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pCrunch
from pCrunch import FatigueParams
from pCrunch.openfast_readers import OpenFASTBinary

CHANNELS = ("TwrBsMyt", "RootMyc1", "RotTorq")
SLOPES = (4.0, 10.0)


def main() -> None:
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(pCrunch.__file__).parent / "test" / "data" / "DLC1p1"
    out = {}
    for f in sorted(folder.glob("*.outb")):
        o = OpenFASTBinary(str(f))
        o.read()
        t = o.data[:, o.channels.index("Time")]
        row = {}
        for ch in CHANNELS:
            x = o.data[:, o.channels.index(ch)] * 1e3  # kN m -> N m
            for m in SLOPES:
                row[f"{ch}_m{m:g}"] = float(FatigueParams(slope=m).compute_del(x, t[-1] - t[0], rainflow_bins=100))
        out[f.name] = row
    sys.stdout.write(json.dumps(out) + "\n")


if __name__ == "__main__":
    main()
