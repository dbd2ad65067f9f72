"""Clean shutdown of ``windcontrol emulate`` on a real rig (issue 10, item 4): Ctrl-C (SIGINT) or SIGTERM must
leave the drive's torque reference at 0 — checked on the rig itself, which here runs as its own process
(``windcontrol rig --virtual``, reached through a port file as real hardware would be), so it outlives the
emulator and can be asked afterwards.

Waits are polls with deadlines of several seconds (loaded 2-core machine); nothing asserts timing.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from windcontrol import load_turbine
from windcontrol.emulator.reference import steady_state
from windcontrol.emulator.rig import RigControl
from windcontrol.emulator.session import start_virtual_rig, stop_process


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_leaves_torque_reference_zero(tmp_path, sig, status, free_port):
    rig, ports = start_virtual_rig(tmp_path / "ports.json", seed=5, load=2.0)
    ctl = RigControl(ports["control"])
    emu = None
    try:
        ctl.set("omega", round(steady_state(load_turbine("small300w"), 9.0, 2.0)["omega"], 3))
        emu = subprocess.Popen([sys.executable, "-m", "windcontrol.cli", "emulate", "--turbine", "small300w",
                                "--rig", str(tmp_path / "ports.json"), "--http", f"127.0.0.1:{free_port()}",
                                "--wind", "9", "--io-timeout", "0.008"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        # the loop drives the rig: near the 9 m/s equilibrium the turbine's aero torque is a few N m
        end = time.monotonic() + 90.0
        while abs(ctl.state()["torque_ref"]) < 0.5:
            assert emu.poll() is None, emu.stderr.read().decode()[-2000:]
            assert time.monotonic() < end, "the emulator never commanded torque on the rig"
            time.sleep(0.1)
        emu.send_signal(sig)
        rc = emu.wait(timeout=30)
        assert rc == status, emu.stderr.read().decode()[-2000:]
        st = ctl.state()
        assert st["torque_ref"] == 0.0  # exactly: the shutdown writes 0 % to parameter 04.08
    finally:
        if emu is not None and emu.poll() is None:
            emu.kill()
        ctl.close()
        stop_process(rig)
