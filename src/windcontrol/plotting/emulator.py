"""Figures of the emulator validation study (matplotlib Agg; returned, never shown)."""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["validation_figures"]


def validation_figures(result: Any) -> list[tuple[Any, str, str]]:
    """The figures of the emulator validation study (a ``ValidationResult``) as (figure, file name, caption)."""
    out = []
    rows = result.steady
    loads = [r["load"] for r in rows]
    panels = [("power", "power [W]"), ("voltage_ll", "line voltage [V]"), ("current", "current [A]"),
              ("frequency", "electrical frequency [Hz]"), ("tsr", "TSR [-]"), ("rpm", "rotor speed [rpm]"),
              ("torque", "generator torque [N m]")]
    fig, axes = plt.subplots(2, 4, figsize=(14, 6))
    for ax, (k, label) in zip(axes.flat, panels, strict=False):
        ax.plot(loads, [r[f"{k}_model"] for r in rows], "k-", label="turbine model")
        ax.plot(loads, [r[f"{k}_emulator"] for r in rows], "ro", label="emulator (virtual rig)")
        ax.set_xlabel("load [Ω]")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    axes.flat[-1].axis("off")
    fig.suptitle(f"Steady state at {result.settings.wind:g} m/s across the load bank")
    out.append((fig, "steady_state", "Measured by the emulator (drive speed, RMS meters) vs the turbine model."))
    if result.traces:
        fig, axes = plt.subplots(1, len(result.traces), figsize=(3.6 * len(result.traces), 3.4), squeeze=False)
        for ax, tr in zip(axes[0], result.traces, strict=True):
            ax.plot(tr["t"], tr["omega"], "r-", lw=1, label="emulator")
            ax.plot(tr["t"], tr["omega_model"], "k--", lw=1, label="model (J_t)")
            ax.set_title(tr["name"], fontsize=8)
            ax.set_xlabel("time after step [s]")
            ax.grid(True, alpha=0.3)
        axes[0][0].set_ylabel("rotor speed [rad/s]")
        axes[0][0].legend(fontsize=8)
        out.append((fig, "load_steps", "Load steps: compensation on and off with inertia emulation, and "
                    "without inertia emulation (compensation on)."))
    if result.turbulence_traces:
        trs = result.turbulence_traces
        fig, axes = plt.subplots(3, 1, figsize=(11, 7.5), sharex=True)
        axes[0].plot(trs[0]["t"], trs[0]["wind"], "b-", lw=0.8)
        axes[0].set_ylabel("wind [m/s]")
        axes[1].plot(trs[0]["t"], trs[0]["omega_model"], "k-", lw=1.2, label="simulated turbine (J_t)")
        for tr, style in zip(trs, ("r-", "g-"), strict=False):
            axes[1].plot(tr["t"], tr["omega"], style, lw=0.8, label=f"rig, {tr['name']}")
        axes[1].set_ylabel("rotor speed [rad/s]")
        axes[1].legend(fontsize=8)
        for tr, style in zip(trs, ("r-", "g-"), strict=False):
            axes[2].plot(tr["t"], tr["omega"] - tr["omega_model"], style, lw=0.8, label=tr["name"])
        axes[2].axhline(0.0, color="k", lw=0.5)
        axes[2].set_ylabel("rig − simulated [rad/s]")
        axes[2].set_xlabel("time [s]")
        axes[2].legend(fontsize=8)
        for ax in axes:
            ax.grid(True, alpha=0.3)
        out.append((fig, "turbulence", "Turbulent wind: the rig's speed with inertia emulation on and off beside "
                    "the simulated 1.81 kg m² turbine fed the same wind."))
    return out
