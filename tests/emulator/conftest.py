"""Fixtures of the emulator tests: one virtual rig process per module, reached only through its ptys.

Every process a fixture starts is stopped in its finaliser (SIGTERM, then SIGKILL after 5 s).
"""

from __future__ import annotations

import socket

import pytest

from windcontrol.emulator.rig import RigControl
from windcontrol.emulator.session import start_virtual_rig, stop_process


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """(ports, RigControl) of a fresh ``windcontrol rig --virtual`` process (seed 7)."""
    port_file = tmp_path_factory.mktemp("rig") / "ports.json"
    proc, ports = start_virtual_rig(port_file, seed=7)
    ctl = RigControl(ports["control"])
    try:
        yield ports, ctl
    finally:
        ctl.close()
        stop_process(proc)


@pytest.fixture(scope="session")
def small300w():
    from windcontrol.models.turbine import load_turbine

    return load_turbine("small300w")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def free_port():
    """A callable giving a TCP port on 127.0.0.1 that was free a moment ago (the OS picks it)."""
    return _free_port
