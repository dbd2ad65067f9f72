"""Load sweep: 12 mean winds (3…25 m/s every 2 m/s) × 6 seeds × 600 s (72 runs) of the nrel5mw full plant as one
``simulate_batch``, then rainflow DELs (m = 3, 4, 10, three channels), lifetime DELs and AEP.

Usage::

    python benchmarks/bench_loads.py                  # baseline controller, 600 s analysed + 60 s lead-in
    python benchmarks/bench_loads.py --controller lqr --lead-in 0

Printed: wind synthesis, first batch (includes compilation), second batch (warm), post-processing [s], the
scenario-steps per second of the warm batch, and the lifetime DELs and AEP. Target: warm batch ≤ 10 s.
"""

from __future__ import annotations

import argparse
import time

import windcontrol  # noqa: F401  (float64)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--controller", default="baseline", choices=["baseline", "pid", "lqr"])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--lead-in", type=float, default=60.0)
    args = ap.parse_args()
    from windcontrol.models.turbine import load_turbine
    from windcontrol.studies import loads as L

    t = load_turbine("nrel5mw")
    if args.controller == "baseline":
        from windcontrol.control.baseline import baseline_controller

        ctrl = baseline_controller(t, dt=0.01)
    elif args.controller == "pid":
        from windcontrol.control.pitch import wind_scheduled_pid

        ctrl = wind_scheduled_pid(t, dt=0.01)
    else:
        from windcontrol.control.lqr_mimo import mimo_lqr

        ctrl = mimo_lqr(t, dt=0.01)
    winds = tuple(float(v) for v in range(3, 26, 2))
    s = L.LoadSweepSettings(winds=winds, seeds=args.seeds, duration=args.duration, lead_in=args.lead_in)
    t0 = time.perf_counter()
    L._records(t, s, 11.0)
    t_wind = time.perf_counter() - t0
    out = []
    for _ in range(2):
        t0 = time.perf_counter()
        res = L.load_sweep(t, ctrl, s)
        out.append((time.perf_counter() - t0, res.seconds))
    n_runs = len(winds) * args.seeds
    steps = n_runs * round((args.duration + args.lead_in) / s.dt)
    print(f"controller {args.controller}: {len(winds)} winds × {args.seeds} seeds = {n_runs} runs × "
          f"{args.duration:g} s (+ {args.lead_in:g} s lead-in), dt = {s.dt:g} s")
    print(f"wind synthesis          {t_wind:7.2f} s")
    print(f"batch, first (compile)  {out[0][1]:7.2f} s   (sweep total {out[0][0]:.2f} s)")
    print(f"batch, warm             {out[1][1]:7.2f} s   (sweep total {out[1][0]:.2f} s)")
    print(f"post-processing (warm)  {out[1][0] - out[1][1] - t_wind:7.2f} s   (rainflow DELs, lifetime, AEP)")
    print(f"throughput (warm)       {steps / out[1][1]:.3g} scenario-steps/s")
    print(f"AEP (Rayleigh 8.5 m/s)  {res.aep / 3.6e9:.0f} MWh")
    for k in ("DEL_tower_base_m4", "DEL_blade_root_m10", "DEL_shaft_m4"):
        print(f"lifetime {k:20s} {res.lifetime[k] / 1e3:9.0f} kN m")


if __name__ == "__main__":
    main()
