"""The device classes against the virtual rig process, over real pseudo-terminals."""

from __future__ import annotations

import math
import time

import pytest

from windcontrol.emulator.compensation import pmsg_current, pmsg_torque
from windcontrol.emulator.devices import GwInstekGDS820C, MentorDrive, TektronixTPS2024
from windcontrol.emulator.reference import circuit_of
from windcontrol.errors import ConfigError, DeviceError
from windcontrol.models.generator import pmsg_operating_point


@pytest.fixture
def devices(rig):
    ports, ctl = rig
    ctl.reset()
    d = MentorDrive(ports["drive"], timeout=0.05, retries=2, framing="8N1")
    i = TektronixTPS2024(ports["current_meter"], timeout=0.05)
    v = GwInstekGDS820C(ports["voltage_meter"], timeout=0.05)
    yield d, i, v, ctl
    for dev in (d, i, v):
        dev.close()
    ctl.reset()


def test_pmsg_float_matches_library(small300w):
    circ = circuit_of(small300w)
    for w, r in ((10.0, 0.5), (56.5, 2.0), (90.0, 12.0)):
        op = pmsg_operating_point(circ, w, r)
        assert pmsg_torque(circ, w, r) == pytest.approx(float(op.torque), rel=1e-12)
        assert pmsg_current(circ, w, r) == pytest.approx(float(op.current), rel=1e-12)


def test_setup_speed_torque_and_meters(devices):
    d, i, v, ctl = devices
    d.write_torque(2.0)
    assert ctl.state()["torque_ref"] == 0.0, "before the set-up sequence the drive must ignore 04.08"
    d.setup()
    assert ctl.state()["torque_mode"] is True
    ctl.set("omega", 50.0)
    assert d.read_speed() == pytest.approx(50.0, abs=2 * math.pi / 60 * 0.1)  # 0.1 rpm resolution
    d.write_torque(5.0)
    assert ctl.state()["torque_ref"] == pytest.approx(5.0, abs=0.005)  # 0.01 % of 40 N m = 4 mN m
    i.setup()
    v.setup()
    cur, volt = i.read(), v.read()
    st = ctl.state()
    # meter noise σ = 0.2 % (seeded): 1 % is 5 σ
    assert cur == pytest.approx(st["current"], rel=0.01)
    assert volt == pytest.approx(math.sqrt(3) * cur * st["load"], rel=0.02)
    with pytest.raises(DeviceError, match=r"expected within ±150 %"):
        d.write_torque(100.0)


def test_unknown_parameter_and_wrong_instrument(devices, rig):
    d, i, v, ctl = devices
    with pytest.raises(DeviceError, match=r"read 99.99: expected a data reply, found EOT \(unknown parameter\)"):
        d.read_parameter("99.99")
    with pytest.raises(DeviceError, match="expected ACK, found NAK"):
        d.write_parameter("55.55", 1)
    ports, _ = rig
    with pytest.raises(DeviceError, match="cannot open serial port .*exclusively lock"):
        GwInstekGDS820C(ports["current_meter"])  # still held by the fixture's Tektronix
    i.close()
    wrong = GwInstekGDS820C(ports["current_meter"], timeout=0.05)  # a Tektronix on that port
    try:
        with pytest.raises(DeviceError, match="expected an identity containing 'GDS-820C', found b'TEKTRONIX"):
            wrong.setup()
    finally:
        wrong.close()


def test_missing_port_and_bad_settings():
    with pytest.raises(DeviceError, match="expected a serial port at '/dev/does-not-exist', found no such device"):
        MentorDrive("/dev/does-not-exist")
    with pytest.raises(ConfigError, match="framing: expected '7E1' or '8N1', found '9X9'"):
        MentorDrive("/dev/null", framing="9X9")


def test_corrupted_checksum_is_detected_and_retried(devices):
    d, _, _, ctl = devices
    d.setup()
    d.retries = 4
    ctl.set("omega", 30.0)
    ctl.fault("drive", "corrupt", 0.2)  # a fifth of the replies have a wrong BCC (rig seed 7)
    for _ in range(20):
        # the shaft coasts down from 30 rad/s; a corrupted frame would raise, never give a value
        assert 0.0 <= d.read_speed() <= 30.01
    assert d.counters.checksum_errors > 0 and d.counters.retries >= d.counters.checksum_errors
    ctl.fault("drive", "corrupt", 1.0)
    with pytest.raises(DeviceError, match=r"checksum: expected BCC .* \(after 5 attempts\)"):
        d.read_speed()


def test_silent_nak_slow_and_overrange(devices):
    d, i, _, ctl = devices
    d.setup()
    i.setup()
    ctl.fault("drive", "silent")
    t = time.monotonic()
    with pytest.raises(DeviceError, match=r"timeout: expected 1 bytes within 50.0 ms.*after 3 attempts"):
        d.read_speed()
    assert time.monotonic() - t < 3 * 0.05 + 0.1
    ctl.fault("drive", "nak", 1.0)
    with pytest.raises(DeviceError, match="found NAK"):
        d.write_torque(1.0)
    ctl.fault("drive", "slow", 0.2)  # answers after 200 ms > the 50 ms deadline; the late answer is discarded
    with pytest.raises(DeviceError, match="timeout"):
        d.read_speed()
    ctl.fault("drive", "none")
    time.sleep(0.25)
    assert d.read_speed() == pytest.approx(0.0, abs=0.01)  # not the stale late reply's frame mixed in
    ctl.fault("current", "overrange")
    with pytest.raises(DeviceError, match="instrument's error value '9.9000E"):
        i.read()


def test_rig_control_rejects_bad_values(rig):
    _, ctl = rig
    with pytest.raises(ConfigError, match=r"SET load: expected one of the load bank \[0.5, .*found 2.5"):
        ctl.set("load", 2.5)
    with pytest.raises(ConfigError, match="FAULT: expected a device"):
        ctl.fault("drive", "explode")


def test_rig_ports_are_owner_only(rig):
    """Issue 19, point 1: the rig's pseudo-terminals are channels between the rig, the loop and the dashboard.
    openpty leaves them 0620 (group tty may write into them, e.g. with write(1)); only their owner may open
    them."""
    import os
    import stat

    ports, _ = rig
    for role in ("drive", "current_meter", "voltage_meter", "control"):
        st = os.stat(ports[role])
        assert st.st_uid == os.getuid() and stat.S_IMODE(st.st_mode) == 0o600, (role, oct(st.st_mode))
