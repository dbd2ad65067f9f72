"""Mentor II frames, BCC and SCPI parsing against hand-worked examples; seeded fuzzing of every parser."""

from __future__ import annotations

import random

import pytest

from windcontrol.emulator.devices import mentor as m
from windcontrol.emulator.devices.mentor import TorqueCalibration
from windcontrol.emulator.devices.scpi import parse_scpi_number
from windcontrol.errors import ConfigError, DeviceError


def test_bcc_hand_worked():
    # "0408" "0" ETX: 0x30^0x34=0x04, ^0x30=0x34, ^0x38=0x0C, ^0x30=0x3C, ^0x03=0x3F -> '?' (>= 32, kept)
    assert m.bcc(b"04080\x03") == 0x3F
    # "0412" "1" ETX: 0x04, ^0x31=0x35, ^0x32=0x07, ^0x31=0x36, ^0x03=0x35 -> '5'
    assert m.bcc(b"04121\x03") == ord("5")
    # "0714" "0" ETX: 0x07, ^0x31=0x36, ^0x34=0x02, ^0x30=0x32, ^0x03=0x31 -> '1'
    assert m.bcc(b"07140\x03") == ord("1")
    # "0408" "10" ETX: six 0x3X characters cancel the high nibble: 0^4^0^8^1^0 = 0x0D, ^0x03 = 0x0E = 14 < 32
    # -> 14 + 32 = 46 = '.'
    assert m.bcc(b"040810\x03") == ord(".")


def test_write_and_read_frames_hand_worked():
    assert m.encode_address(1) == b"0011"
    assert m.encode_address(23) == b"2233"
    assert m.encode_write(1, "04.08", b"0") == b"\x040011\x0204080\x03?"
    assert m.encode_write(1, "0412", m.format_write_data(1, 0)) == b"\x040011\x0204121\x035"
    assert m.encode_read(1, "03.03") == b"\x0400110303\x05"
    # reply to a speed read of 382.04 rpm: STX "0303" "382.0" ETX BCC
    # 0x30^0x33^0x30^0x33 = 0x00; ^'3'=0x33, ^'8'=0x0B, ^'2'=0x39, ^'.'=0x17, ^'0'=0x27, ^ETX=0x24 -> '$'
    frame = m.encode_reply("03.03", 382.04)
    assert frame == b"\x020303382.0\x03$"
    assert m.decode_reply(frame, "03.03") == pytest.approx(382.0)


@pytest.mark.parametrize("value, text", [(0, b"0"), (12.5, b"12.5"), (-3.25, b"-3.25"), (100.0, b"100"),
                                         (12.345, b"12.35"), (123.456, b"123.5")])
def test_write_data_format(value, text):
    assert m.format_write_data(value, 2) == text


@pytest.mark.parametrize("value, text", [(382.04, b"382.0"), (0.0, b"0.000"), (-3, b"-3.00"), (12345, b"12345"),
                                         (-123, b"-0123")])
def test_reply_data_format(value, text):
    assert m.format_reply_data(value) == text


def test_reply_defects_are_named():
    good = m.encode_reply("03.03", 100.0)
    with pytest.raises(DeviceError, match=r"checksum: expected BCC 0x.., found 0x"):
        m.decode_reply(good[:-1] + bytes([good[-1] ^ 1]), "03.03")
    with pytest.raises(DeviceError, match="expected parameter 0303, found b'0408'"):
        m.decode_reply(m.encode_reply("04.08", 1.0), "03.03")
    with pytest.raises(DeviceError, match="EOT .unknown parameter."):
        m.decode_reply(bytes([m.EOT]), "99.99")
    with pytest.raises(DeviceError, match="expected a 12-byte reply"):
        m.decode_reply(good[:7], "03.03")
    with pytest.raises(ConfigError, match="expected 'MM.PP'"):
        m.encode_read(1, "4.8")
    with pytest.raises(ConfigError, match="address: expected an integer 0–99, found 100"):
        m.encode_address(100)
    with pytest.raises(DeviceError, match="fits in 5 characters"):
        m.format_write_data(123456.0)


def test_decode_request_round_trip_and_errors():
    req = m.decode_request(m.encode_write(1, "04.08", b"12.5"))
    assert (req.kind, req.address, req.parameter, req.data) == ("write", 1, "04.08", b"12.5")
    assert m.decode_request(m.encode_read(1, "03.03")).parameter == "03.03"
    bad = m.encode_write(1, "04.08", b"12.5")
    with pytest.raises(DeviceError, match="checksum"):
        m.decode_request(bad[:-1] + b"!")
    with pytest.raises(DeviceError, match="doubled digits"):
        m.decode_request(b"\x040123\x0204080\x03?")


def test_calibration_and_out_of_range_torque():
    cal = TorqueCalibration.fit([0.4, 4.0, 8.0], [1.0, 10.0, 20.0])
    assert cal.nm_per_percent == pytest.approx(0.4)
    assert cal.to_percent(6.0) == pytest.approx(15.0)
    with pytest.raises(DeviceError, match=r"expected within ±150 % \(±60 N m\), found 100.0 N m = 250 %"):
        TorqueCalibration(0.4).to_percent(100.0)
    with pytest.raises(ConfigError, match="nm_per_percent: expected a positive number"):
        TorqueCalibration(0.0)


def test_scpi_strict_parsing():
    assert parse_scpi_number(b"2.345E0\n") == pytest.approx(2.345)
    assert parse_scpi_number(b"-1.5e-03\r\n") == pytest.approx(-1.5e-3)
    with pytest.raises(DeviceError, match="error value '9.9E37'"):
        parse_scpi_number(b"9.9E37\n")
    with pytest.raises(DeviceError, match="expected one bare number.*found b':MEASU:IMM:VAL 2.3'"):
        parse_scpi_number(b":MEASU:IMM:VAL 2.3\n")
    for bad in (b"\n", b"2.3V\n", b"2.3,4.5\n", b"nan\n", b"inf\n"):
        with pytest.raises(DeviceError, match="expected one bare number"):
            parse_scpi_number(bad)
    with pytest.raises(DeviceError, match="ending in LF"):
        parse_scpi_number(b"2.3")


def test_fuzz_parsers_only_raise_device_errors():
    """5000 random/truncated/bit-flipped inputs (seed 12345): each parser returns or raises DeviceError."""
    rng = random.Random(12345)
    valid = [m.encode_reply("03.03", 382.0), m.encode_write(1, "04.08", b"12.5"), m.encode_read(1, "03.03"),
             b"2.345E0\n"]
    accepted = 0
    for _ in range(5000):
        base = rng.choice(valid)
        kind = rng.randrange(3)
        if kind == 0:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(16)))
        elif kind == 1:
            data = base[:rng.randrange(len(base) + 1)]
        else:
            b = bytearray(base)
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
            data = bytes(b)
        for parse in (lambda d: m.decode_reply(d, "03.03"), m.decode_request, parse_scpi_number):
            try:
                parse(data)
                accepted += 1
            except DeviceError:
                pass
    assert accepted > 0  # untouched prefixes of valid frames still decode


def test_with_retries_counts_each_kind_and_names_the_attempts():
    from windcontrol.emulator.devices.base import DeviceCounters, with_retries
    from windcontrol.errors import DeviceError

    c = DeviceCounters()
    failures = iter([DeviceError("drive: timeout after 50 ms"), DeviceError("drive: checksum 0x12, found 0x13")])

    def once():
        exc = next(failures, None)
        if exc is not None:
            raise exc
        return 42.0

    assert with_retries(c, 2, "read 03.03", once) == 42.0
    assert c.as_dict() == {"requests": 3, "timeouts": 1, "checksum_errors": 1, "naks": 0, "parse_errors": 0,
                           "retries": 2}
    c2 = DeviceCounters()

    def nak():
        raise DeviceError("drive: write 04.08: NAK")

    with pytest.raises(DeviceError, match=r"NAK \(after 2 attempts\)"):
        with_retries(c2, 1, "write 04.08", nak)
    assert (c2.naks, c2.requests, c2.retries) == (2, 2, 1)
