"""OpenFAST cross-checks (issue 21). Prints:

A. iea15mw against OpenFAST's own linearisation of the IEA-15 UMaineSemi (ROSCO's 240 .lin files, 12 azimuths
   averaged per wind): the inertia seen by the generator J = -N/B[Ω̇, GenTq] and the aerodynamic sensitivities
   ∂Q/∂θ = J·B[Ω̇, θ_coll], ∂Q/∂V = J·B[Ω̇, V], ∂Q/∂Ω = J·A[Ω̇, Ω] across region 3, against windcontrol's trim and
   Jacobians (operating_schedule) of the shipped iea15mw at the same winds.
B. DELs of pCrunch's DLC 1.1 runs: windcontrol (`loads --openfast-outputs`) against pCrunch proper, run in the
   throw-away venv /tmp/venv-pcrunch (benchmarks/bench_openfast_pcrunch.py), when that venv exists.

Run: .venv/bin/python benchmarks/bench_openfast.py
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from windcontrol.analysis.openfast_loads import openfast_loads
from windcontrol.io.openfast import read_linearization
from windcontrol.linear.operating import operating_schedule
from windcontrol.models.turbine import load_turbine


def _pkg(name: str) -> Path:
    return Path(next(iter(importlib.util.find_spec(name).submodule_search_locations)))


def part_a() -> None:
    lin_dir = _pkg("Examples") / "Test_Cases/IEA-15-240-RWT/IEA-15-240-RWT-UMaineSemi/linearizations"
    t = load_turbine("iea15mw")
    n = t.gearbox_ratio
    rows = []
    for w in range(7, 20):  # lin_07 … lin_19: 12 … 24 m/s (region 3)
        lin = read_linearization(sorted(lin_dir.glob(f"lin_{w:02d}.*.lin")))
        r = lin.index("states", "First time derivative of Variable speed generator")[0]
        J = -n / lin.B[r, lin.index("inputs", "ED Generator torque")[0]]
        ip = lin.index("inputs", "collective blade-pitch")[0]
        rows.append((lin.wind_speed, lin.rotor_speed, J, J * lin.B[r, ip],
                     J * lin.B[r, lin.index("inputs", "horizontal wind speed")[0]], J * lin.A[r, r], lin.u_op[ip]))
    winds = np.array([x[0] for x in rows])
    s = operating_schedule(t, winds)
    j_wc = t.params.J_t + t.params.J_g
    print(f"A. iea15mw vs OpenFAST .lin (UMaineSemi, 12 azimuths averaged); J_wc (J_t + J_g) = {j_wc:.4e} kg m^2")
    print("wind  rpm_lin rpm_wc  J_lin      J ratio  dQdpitch lin/wc [N m/rad]      ratio  dQdwind lin/wc [N m s/m]"
          "   ratio  dQdomega lin/wc [N m s/rad]   ratio")
    for i, (v, om, J, qp, qv, qw, _) in enumerate(rows):
        a, b, c = s.dqa_dpitch[i], s.dqa_dwind[i], s.dqa_domega[i]
        print(f"{v:4.0f}  {om * 30 / np.pi:6.3f} {s.omega_r[i] * 30 / np.pi:6.3f}  {J:.4e} {j_wc / J:6.3f}  "
              f"{qp:.3e} / {a:.3e}  {a / qp:6.3f}  {qv:.3e} / {b:.3e}  {b / qv:6.3f}  "
              f"{qw:.3e} / {c:.3e}  {c / qw:6.3f}")
    print(f"pitch at trim [deg]: lin {[round(float(np.degrees(x[6])), 2) for x in rows]}")
    print(f"                     wc  {[round(float(np.degrees(p)), 2) for p in s.pitch]}")


def part_b() -> None:
    folder = _pkg("pCrunch") / "test" / "data" / "DLC1p1"
    wc = openfast_loads(folder, ("TwrBsMyt", "RootMyc1", "RotTorq"), (4.0, 10.0))
    names = {"tower_base_my": "TwrBsMyt", "blade_root_my": "RootMyc1", "torque_shaft": "RotTorq"}
    py = Path("/tmp/venv-pcrunch/bin/python")
    pc = None
    if py.exists():
        out = subprocess.run([str(py), str(Path(__file__).with_name("bench_openfast_pcrunch.py")), str(folder)],
                             capture_output=True, text=True, check=True, timeout=600)
        pc = json.loads(out.stdout.strip().splitlines()[-1])
    print("B. DEL [N m] of pCrunch's DLC 1.1 runs (10 s each, N_eq = 1 Hz x 10 s): windcontrol (ASTM exact, residue as"
          " half cycles) vs pCrunch 2.1.5 (fatpack, 256 levels, 100 bins)")
    for run in wc["runs"]:
        for key, v in run["DEL"].items():
            ch, m = key.rsplit("_m", 1)
            ref = pc[run["file"]][f"{names[ch]}_m{m}"] if pc else float("nan")
            print(f"{run['file']:34s} {names[ch]:9s} m={m:>2s}  wc {v:.4e}  pCrunch {ref:.4e}  "
                  f"wc/pCrunch {v / ref:6.3f}")


if __name__ == "__main__":
    part_a()
    part_b()
    sys.stdout.flush()
