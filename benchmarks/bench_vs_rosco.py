"""windcontrol's closed loop against ROSCO 2.10.6's simple simulation on the same wind record (issue 20).

* windcontrol: the nrel5mw full 8-state plant + baseline controller, ``simulate`` warm in process (best of
  ``--repeat``), dt = 0.01 s;
* ROSCO: ``rosco.toolbox.sim.Sim.sim_ws_series`` (1-DOF rotor + ROSCO's compiled ``libdiscon.so``) with the NREL 5-MW
  example deck tuned by ROSCO's own toolbox (``Examples/Tune_Cases/NREL5MW.yaml``), dt = 0.025 s as in ROSCO's example
  04, in a throw-away venv (``--rosco-python``, default ``/tmp/venv-rosco/bin/python``; ``pip install rosco==2.10.6``
  there, never in ``.venv``); only the ``sim_ws_series`` call is timed (best of ``--repeat``).

Both run the same 660 s NTM record (class B, 12 m/s, seed 1), on this machine in the same run; the ratio is printed.
Run: ``.venv/bin/python benchmarks/bench_vs_rosco.py [--duration 660] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import windcontrol  # noqa: F401  (float64)
from windcontrol.control.baseline import baseline_controller
from windcontrol.models import wind as W
from windcontrol.models.turbine import load_turbine
from windcontrol.sim import ActuatorLimits, simulate

ROSCO_RUN = r'''
import json, os, sys, time, contextlib, io
import numpy as np
from rosco import discon_lib_path
from rosco.toolbox import controller as RC, turbine as RT, sim as RS, control_interface as CI
from rosco.toolbox.utilities import write_DISCON
from rosco.toolbox.inputs.validation import load_rosco_yaml
import rosco
ex = os.path.join(os.path.dirname(os.path.dirname(rosco.__file__)), "Examples")
if not os.path.isdir(ex):
    ex = os.path.join(os.path.dirname(rosco.__file__), "..", "Examples")
tune = os.path.join(ex, "Tune_Cases")
inps = load_rosco_yaml(os.path.join(tune, "NREL5MW.yaml"))
pp, tp, cp = inps["path_params"], inps["turbine_params"], inps["controller_params"]
out, rec, repeat = sys.argv[1], sys.argv[2], int(sys.argv[3])
with contextlib.redirect_stdout(io.StringIO()):
    turbine = RT.Turbine(tp)
    turbine.load_from_fast(pp["FAST_InputFile"], os.path.join(tune, pp["FAST_directory"]), rot_source="txt",
                           txt_filename=os.path.join(tune, pp["rotor_performance_filename"]))
    ctrl = RC.Controller(cp)
    ctrl.tune_controller(turbine)
    param = os.path.join(out, "DISCON.IN")
    write_DISCON(turbine, ctrl, param_file=param, txt_filename=os.path.join(tune, pp["rotor_performance_filename"]))
d = np.load(rec)
t, ws = d["t"], d["ws"]
times = []
for k in range(repeat):
    with contextlib.redirect_stdout(io.StringIO()):
        ci = CI.ControllerInterface(discon_lib_path, param_filename=param, sim_name=f"sim{k}")
        sim = RS.Sim(turbine, ci)
        t0 = time.perf_counter()
        sim.sim_ws_series(t, ws, rotor_rpm_init=10.0, make_plots=False)
        times.append(time.perf_counter() - t0)  # (sim_ws_series unloads the library itself)
print(json.dumps({"seconds": times, "n_steps": int(t.size), "rotor_rpm_end": float(sim.rot_speed[-1] * 30 / np.pi)}))
'''


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=660.0, help="record length [s]")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of each side [-]")
    ap.add_argument("--rosco-python", default="/tmp/venv-rosco/bin/python", help="interpreter with rosco==2.10.6")
    args = ap.parse_args()
    dt = 0.01
    t = load_turbine("nrel5mw")
    plant, ctrl = t.plant("full"), baseline_controller(t, dt=dt)
    wind = W.kaimal(12.0, args.duration, dt, 1, hub_height=t.hub_height)
    x0, u0 = ctrl.initial_plant_state(plant, float(wind.values[0]))
    act = ActuatorLimits.for_turbine(t)

    def run():
        return simulate(plant, ctrl, wind, duration=args.duration, dt_plant=dt, x0=x0, u0=u0, actuators=act,
                        log=["omega_r", "pitch", "power"], decimation=100)

    run()
    walls = []
    for _ in range(args.repeat):
        w0 = time.perf_counter()
        run()
        walls.append(time.perf_counter() - w0)
    wc = min(walls)
    print(f"windcontrol full 8-state plant + baseline, {args.duration:g} s at dt = {dt} s, warm in process: "
          f"best {wc * 1e3:.0f} ms of {args.repeat} ({', '.join(f'{w * 1e3:.0f}' for w in walls)} ms)")
    if not Path(args.rosco_python).exists():
        print(f"ROSCO: {args.rosco_python} not found (python -m venv /tmp/venv-rosco && "
              "/tmp/venv-rosco/bin/pip install rosco==2.10.6); ratio not measured")
        return
    dt_r = 0.025
    tr = np.arange(0.0, args.duration, dt_r)
    ws = np.interp(tr, dt * np.arange(wind.values.size), wind.values)
    with tempfile.TemporaryDirectory() as tmp:
        rec = os.path.join(tmp, "wind.npz")
        np.savez(rec, t=tr, ws=ws)
        r = subprocess.run([args.rosco_python, "-c", ROSCO_RUN, tmp, rec, str(args.repeat)], capture_output=True,
                           text=True, timeout=1800, cwd=tmp)
    if r.returncode != 0:
        print("ROSCO run failed:", r.stderr.strip().splitlines()[-3:])
        return
    out = json.loads(r.stdout.strip().splitlines()[-1])
    ro = min(out["seconds"])
    print(f"ROSCO 2.10.6 simple simulation (1-DOF rotor + libdiscon.so), same record at dt = {dt_r} s "
          f"({out['n_steps']} steps): best {ro:.2f} s of {args.repeat} "
          f"({', '.join(f'{s:.2f}' for s in out['seconds'])} s); final rotor speed {out['rotor_rpm_end']:.2f} rpm")
    print(f"ratio ROSCO / windcontrol: {ro / wc:.0f}x (goal >= 100x); load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    sys.exit(main())
