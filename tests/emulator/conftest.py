"""Fixtures of the emulator tests: one virtual rig process per module, reached only through its ptys.

Every process a fixture starts is stopped in its finaliser (SIGTERM, then SIGKILL after 5 s).
"""

from __future__ import annotations

import socket
import threading
from collections import deque
from collections.abc import Callable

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


def _drain(stream) -> Callable[[], str]:
    """Read ``stream`` (a child's stderr pipe) in a thread so the child never blocks on a full pipe (its loop
    logs every trip); returns a getter of the last 20 kB read."""
    chunks: deque[bytes] = deque(maxlen=40)

    def run() -> None:
        for chunk in iter(lambda: stream.read1(512), b""):
            chunks.append(chunk)

    threading.Thread(target=run, daemon=True, name="stderr-drain").start()
    return lambda: b"".join(chunks).decode(errors="replace")


@pytest.fixture(scope="session")
def drain():
    """``drain(proc.stderr)`` → a getter of what the child wrote last (see :func:`_drain`)."""
    return _drain
