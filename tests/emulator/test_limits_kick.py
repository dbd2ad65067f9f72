"""Torque and slew limits and the static-friction kick: the pieces alone against hand-worked ramps, and through the
loop on the virtual rig process (over its ptys), with the rig's own true torque and speed from its control port."""

from __future__ import annotations

import time

import numpy as np
import pytest

from windcontrol.emulator.compensation import StictionKick, TorqueLimiter
from windcontrol.emulator.loop import EmulatorConfig, LoopProcessSpec, build_emulator
from windcontrol.emulator.reference import steady_state
from windcontrol.errors import ConfigError


# -- the pieces --------------------------------------------------------------------------------------------------
def test_limiter_ramps_at_the_slew_rate_and_clips_at_the_limit():
    """Step 0 → 10 N m with slew 50 N m/s and torque_max 4 N m, on random tick intervals (seeded, 5–15 ms): the
    output is the analytic ramp min(50 t, 4), t the summed intervals (exact up to float rounding, 1e-12)."""
    dts = np.random.default_rng(3).uniform(0.005, 0.015, 40)
    lim = TorqueLimiter(-2.0, 4.0, 50.0)
    out = np.array([lim.update(10.0, dt) for dt in dts])
    t = np.cumsum(dts)
    np.testing.assert_allclose(out, np.minimum(50.0 * t, 4.0), rtol=0, atol=1e-12)
    assert out[-1] == 4.0
    # and back down past the lower limit: ramp at −50 N m/s from 4 to the clip at −2
    out = np.array([lim.update(-10.0, dt) for dt in dts])
    np.testing.assert_allclose(out, np.maximum(4.0 - 50.0 * t, -2.0), rtol=0, atol=1e-12)


def test_limiter_passes_small_steps_and_ignores_nonpositive_dt():
    lim = TorqueLimiter(-5.0, 15.0, 300.0)
    assert lim.update(2.0, 0.01) == 2.0  # 2 N m ≤ 300 × 0.01 = 3 N m: no slew limiting
    assert lim.update(9.0, 0.0) == 2.0  # no time, no change
    assert lim.update(9.0, -0.01) == 2.0
    assert lim.update(20.0, 1.0) == 15.0  # clipped at torque_max


def test_limiter_refuses_bad_limits():
    with pytest.raises(ConfigError, match=r"expected torque_min < torque_max, found 5\.0 and 5\.0"):
        TorqueLimiter(5.0, 5.0, 100.0)
    with pytest.raises(ConfigError, match=r"slew limit: expected a positive rate \[N m/s\], found 0\.0"):
        TorqueLimiter(-1.0, 1.0, 0.0)


def test_kick_fires_once_at_standstill_above_cut_in_and_rearms_after_moving():
    k = StictionKick(torque=4.0, duration=0.3, standstill=0.5)
    cut_in = 3.0
    assert k.update(0.0, 2.9, cut_in, 0.0) == 0.0  # below cut-in: nothing
    assert k.update(0.0, 9.0, cut_in, 1.0) == 4.0  # standstill above cut-in: kick …
    assert k.update(0.0, 9.0, cut_in, 1.29) == 4.0  # … for 0.3 s
    assert k.update(0.0, 9.0, cut_in, 1.31) == 0.0  # then off, and not again while still standing
    assert k.update(0.0, 9.0, cut_in, 5.0) == 0.0
    assert k.update(10.0, 9.0, cut_in, 6.0) == 0.0  # turning: none, but re-armed
    assert k.update(0.1, 9.0, cut_in, 7.0) == 4.0  # stopped again above cut-in: a new kick
    assert StictionKick(torque=0.0).update(0.0, 9.0, cut_in, 0.0) == 0.0  # switched off


# -- through the loop on the virtual rig -------------------------------------------------------------------------
def _run(rig, seconds, load, omega0, on_tick, **cfg):
    ports, ctl = rig
    ctl.reset()
    ctl.set("load", load)
    emu = build_emulator(LoopProcessSpec("small300w", ports, EmulatorConfig(**cfg)))
    out = []
    try:
        emu.setup()
        if omega0:
            ctl.set("omega", omega0)
        emu.run(seconds, on_tick=lambda e, s: (out.append(dict(s)), on_tick(e, s)))
    finally:
        emu.close()
        for dev in (emu.drive, emu.current_meter, emu.voltage_meter):
            dev.close()
    return emu, out


def test_loop_torque_step_is_slew_limited_and_clipped(rig, small300w):
    """From the equilibrium at 9 m/s, 2 Ω (Q ≈ 3.3 N m) the wind steps to 13 m/s at 0.5 s (Q_aero ≈ 7 N m) and to
    5 m/s at 1.1 s (λ beyond runaway: Q_aero = 0), with slew 8 N m/s and limits 1–4.5 N m (compensation and
    inertia emulation off, so the command is the limited aero torque).

    The loop's command follows the analytic ramp Q(t) = clip(Q_before ± 8 (t − t_before), 1, 4.5) on the loop's
    own tick times (exact, 1e-9: the limiter uses the same clock differences), holds at each limit while the aero
    torque lies beyond it, and the rig's true motor torque (its history, through the Mentor protocol at 0.01 %
    resolution ≈ 0.004 N m and a 5 ms current loop) ramps at 8 N m/s (±10 %: sampled every 5 ms) and sits at the
    limits (±0.05 N m).
    """
    ports, ctl = rig
    ss = steady_state(small300w, 9.0, 2.0)
    ev = {}

    def script(e, s):
        if s["t"] >= 0.5 and "up" not in ev:
            e.set_wind(13.0)
            ev["up"], ev["up_mono"] = s["t"], time.monotonic()
        elif s["t"] >= 1.1 and "down" not in ev:
            e.set_wind(5.0)
            ev["down"], ev["down_mono"] = s["t"], time.monotonic()

    emu, out = _run(rig, 2.0, 2.0, ss["omega"], script, wind=9.0, compensation=False, inertia_emulation=False,
                    slew=8.0, torque_min=1.0, torque_max=4.5, io_timeout=0.008)
    hist = np.array(ctl.history(ev["up_mono"] - 0.1))
    assert not any(s["tripped"] for s in out)
    t = np.array([s["t"] for s in out])
    q = np.array([s["torque_cmd"] for s in out])
    req = np.array([s["torque_req"] for s in out])
    for key, sign, limit in (("up", 1.0, 4.5), ("down", -1.0, 1.0)):
        i0 = int(np.nonzero(t <= ev[key])[0][-1])  # the tick that set the wind: the next one sees it
        seg = slice(i0 + 1, None if key == "down" else int(np.nonzero(t <= ev["down"])[0][-1]) + 1)
        assert np.all(sign * (req[seg] - limit) > 0.3), key  # the aero torque lies beyond the limit throughout
        ramp = q[i0] + sign * 8.0 * (t[seg] - t[i0])
        expected = np.minimum(ramp, limit) if sign > 0 else np.maximum(ramp, limit)
        np.testing.assert_allclose(q[seg], expected, rtol=0, atol=1e-9, err_msg=key)
        assert q[seg][-1] == limit, key  # reached and held
    # the rig's truth: slope of the motor torque on the way up, and the held values
    ht, hq = hist[:, 0] - ev["up_mono"], hist[:, 2]
    rising = (hq > 3.5) & (hq < 4.3) & (ht < ev["down"] - ev["up"])
    assert rising.sum() >= 10
    assert np.polyfit(ht[rising], hq[rising], 1)[0] == pytest.approx(8.0, rel=0.1)
    t_down = ev["down_mono"] - ev["up_mono"]
    held_hi = (ht > t_down - 0.2) & (ht < t_down)
    assert np.all(np.abs(hq[held_hi] - 4.5) < 0.05)
    held_lo = ht > t_down + (4.5 - 1.0) / 8.0 + 0.1
    assert held_lo.sum() > 20 and np.all(np.abs(hq[held_lo] - 1.0) < 0.05)


KICK_CFG = {"compensation": False, "inertia_emulation": False, "io_timeout": 0.008}


def test_kick_breaks_the_rig_free_at_standstill_above_cut_in(rig):
    """At standstill with 9 m/s (cut-in 3 m/s) the aero torque at λ = 0 is ≈ 0.44 N m, far below the rig's 3.5 N m
    break-away: without a kick the rig stays stuck (ω exactly 0, its true state); with the 4 N m, 0.3 s kick it
    breaks away and turns (true ω above the 0.5 rad/s standstill band during the kick). Compensation is off so
    that only the kick can move it (the PI would wind up to the break-away torque as well).

    This turbine's cq is small at low λ (0.0056 up to λ ≈ 1), below the rig's 1.5 N m running friction, so
    uncompensated the shaft slows after each kick; the kick fires again only once the drive reports standstill
    again (re-armed by having left it) — checked at every rising edge.
    """
    ports, ctl = rig
    first = {}
    _, out = _run(rig, 1.5, 2.0, 0.0, lambda e, s: first.setdefault("t", time.monotonic()), wind=9.0, **KICK_CFG)
    kick = np.array([s["kick"] for s in out])
    t = np.array([s["t"] for s in out])
    om = np.array([s["omega"] for s in out])
    assert kick[0] == 4.0
    assert np.all(kick[t < 0.29] == 4.0)
    assert np.any((kick == 0.0) & (t > 0.31) & (t < 0.4))  # the first kick ended after its 0.3 s
    edges = np.nonzero((kick[1:] > 0) & (kick[:-1] == 0))[0] + 1
    assert np.all(np.abs(om[edges]) < 0.5)
    hist = np.array(ctl.history(first["t"]))  # from the first tick on (after the rig's reset)
    assert hist[:, 1].max() > 0.5 and om.max() > 0.5  # the rig turned; the drive's reading agrees
    _, out = _run(rig, 1.0, 2.0, 0.0, lambda e, s: None, wind=9.0, kick_torque=0.0, **KICK_CFG)
    assert all(s["kick"] == 0.0 for s in out)
    assert ctl.state()["omega"] == 0.0 and all(s["omega"] == 0.0 for s in out)


def test_no_kick_below_cut_in_or_when_turning(rig):
    ports, ctl = rig
    _, out = _run(rig, 0.8, 2.0, 0.0, lambda e, s: None, wind=2.5, **KICK_CFG)
    assert all(s["kick"] == 0.0 for s in out)
    assert ctl.state()["omega"] == 0.0
    _, out = _run(rig, 0.8, 2.0, 40.0, lambda e, s: None, wind=9.0, **KICK_CFG)
    assert all(s["kick"] == 0.0 for s in out)
    assert min(s["omega"] for s in out) > 30.0
