"""Control Techniques Mentor II DC drive over its ANSI X3.28-style serial protocol (SPEC §6).

Frames (ASCII; control characters EOT 0x04, STX 0x02, ETX 0x03, ENQ 0x05, ACK 0x06, NAK 0x15)::

    write   EOT  a a u u  STX  m m p p  d…d (1–5)  ETX  BCC      → ACK (accepted) or NAK (refused)
    read    EOT  a a u u  m m p p  ENQ                          → STX m m p p d d d d d ETX BCC, or EOT (unknown)

The address ``01`` is sent as ``0011`` (each digit twice). BCC is the XOR of every character after STX up to and
including ETX; a result below 32 has 32 added. Unlike the source, every reply's BCC and parameter are checked.

Reset of the drive over serial is not described by the source; it is modelled as writing 1 to ``10.38``
(*assumed*, configurable as ``reset_parameter``).
"""

from __future__ import annotations

import logging
import math
import re
import time
from dataclasses import dataclass

import serial

from windcontrol.emulator.devices.base import DeviceCounters, Drive, SerialLink, with_retries
from windcontrol.errors import ConfigError, DeviceError

__all__ = [
    "EOT", "STX", "ETX", "ENQ", "ACK", "NAK",
    "bcc", "encode_address", "parameter_code", "format_write_data", "format_reply_data",
    "encode_write", "encode_read", "encode_reply", "decode_reply", "decode_request",
    "TorqueCalibration", "MentorDrive", "MENTOR_SETUP",
]

log = logging.getLogger(__name__)

EOT, STX, ETX, ENQ, ACK, NAK = 0x04, 0x02, 0x03, 0x05, 0x06, 0x15
_PARAM_RE = re.compile(r"^(\d{2})\.?(\d{2})$")
_DATA_RE = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)$")
#: the set-up writes of the source, in order ("reset" marks the drive reset between them)
MENTOR_SETUP: tuple[tuple[str, float], ...] = (("07.14", 0), ("08.20", 0), ("reset", 1), ("04.08", 0),
                                               ("04.12", 1), ("04.13", 0))


def bcc(chars: bytes) -> int:
    """Block check character of ``chars`` (everything after STX up to and including ETX).

    Returns the XOR of all bytes, plus 32 when that is below 32 (so the BCC is never a control character).
    """
    x = 0
    for c in chars:
        x ^= c
    return x + 32 if x < 32 else x


def encode_address(address: int) -> bytes:
    """Drive address 0–99 as sent on the line: each digit twice (``1`` → ``b"0011"``)."""
    if not isinstance(address, int) or isinstance(address, bool) or not 0 <= address <= 99:
        raise ConfigError(f"Mentor address: expected an integer 0–99, found {address!r}")
    g, u = divmod(address, 10)
    return f"{g}{g}{u}{u}".encode("ascii")


def parameter_code(parameter: str) -> bytes:
    """``"04.08"`` or ``"0408"`` → ``b"0408"`` (menu and parameter 00–99)."""
    m = _PARAM_RE.match(parameter) if isinstance(parameter, str) else None
    if m is None:
        raise ConfigError(f"Mentor parameter: expected 'MM.PP' (two-digit menu and parameter), found {parameter!r}")
    return (m.group(1) + m.group(2)).encode("ascii")


def _check_value(value: float, what: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise DeviceError(f"{what}: expected a finite value, found {value!r}")
    return v


def format_write_data(value: float, decimals: int = 2) -> bytes:
    """Shortest 1–5 character data field of ``value`` with at most ``decimals`` decimals (``12.5`` → ``b"12.5"``)."""
    v = _check_value(value, "Mentor data")
    for d in range(decimals, -1, -1):
        s = f"{v:.{d}f}"
        if "." in s:
            s = s.rstrip("0").rstrip(".")
        if s in ("-0", "+0"):
            s = "0"
        if len(s) <= 5:
            return s.encode("ascii")
    raise DeviceError(f"Mentor data: expected a value that fits in 5 characters, found {value!r}")


def format_reply_data(value: float) -> bytes:
    """Exactly 5 data characters with as many decimals as fit (``382.04`` → ``b"382.0"``, ``-3`` → ``b"-3.00"``)."""
    v = _check_value(value, "Mentor reply data")
    sign = "-" if v < 0 else ""
    for d in range(4, -1, -1):
        s = f"{abs(v):.{d}f}"
        if len(sign) + len(s) <= 5:
            return (sign + s.rjust(5 - len(sign), "0")).encode("ascii")
    raise DeviceError(f"Mentor reply data: expected a value that fits in 5 characters, found {value!r}")


def encode_write(address: int, parameter: str, data: bytes) -> bytes:
    """Write frame EOT addr STX param data ETX BCC."""
    if not 1 <= len(data) <= 5 or not _DATA_RE.match(data.decode("ascii", "replace")):
        raise DeviceError(f"Mentor write data: expected 1–5 characters of a decimal number, found {data!r}")
    body = parameter_code(parameter) + data + bytes([ETX])
    return bytes([EOT]) + encode_address(address) + bytes([STX]) + body + bytes([bcc(body)])


def encode_read(address: int, parameter: str) -> bytes:
    """Read request EOT addr param ENQ."""
    return bytes([EOT]) + encode_address(address) + parameter_code(parameter) + bytes([ENQ])


def encode_reply(parameter: str, value: float) -> bytes:
    """The drive's answer to a read: STX param 5-data ETX BCC (used by the virtual rig)."""
    body = parameter_code(parameter) + format_reply_data(value) + bytes([ETX])
    return bytes([STX]) + body + bytes([bcc(body)])


def decode_reply(frame: bytes, parameter: str) -> float:
    """Check and decode a read reply for ``parameter``; every defect is a DeviceError naming it.

    Parameters
    ----------
    frame : bytes
        STX m m p p d d d d d ETX BCC (12 bytes).
    parameter : str
        The parameter that was requested ('MM.PP').
    """
    want = parameter_code(parameter)
    if len(frame) == 1 and frame[0] in (EOT, NAK):
        what = "EOT (unknown parameter)" if frame[0] == EOT else "NAK"
        raise DeviceError(f"Mentor read {parameter}: expected a data reply, found {what}")
    if len(frame) != 12:
        raise DeviceError(f"Mentor read {parameter}: expected a 12-byte reply (STX, 4 parameter digits, 5 data, "
                          f"ETX, BCC), found {len(frame)} bytes {frame!r}")
    if frame[0] != STX or frame[10] != ETX:
        raise DeviceError(f"Mentor read {parameter}: expected STX … ETX framing, found {frame!r}")
    expected_bcc = bcc(frame[1:11])
    if frame[11] != expected_bcc:
        raise DeviceError(f"Mentor read {parameter}: checksum: expected BCC 0x{expected_bcc:02x}, "
                          f"found 0x{frame[11]:02x} in {frame!r}")
    if frame[1:5] != want:
        raise DeviceError(f"Mentor read {parameter}: expected parameter {want.decode()}, found {frame[1:5]!r}")
    text = frame[5:10].decode("ascii", "replace")
    if not _DATA_RE.match(text):
        raise DeviceError(f"Mentor read {parameter}: expected 5 characters of a decimal number, found {text!r}")
    return float(text)


@dataclass(frozen=True)
class MentorRequest:
    """A decoded request (virtual-rig side): ``kind`` 'read' or 'write', address, parameter 'MM.PP', data."""

    kind: str
    address: int
    parameter: str
    data: bytes = b""


def decode_request(frame: bytes) -> MentorRequest:
    """Decode a read or write request (strict); a defect is a DeviceError saying what was expected."""
    if len(frame) < 10 or frame[0] != EOT:
        raise DeviceError(f"Mentor request: expected EOT and at least 10 bytes, found {frame!r}")
    addr = frame[1:5].decode("ascii", "replace")
    if not re.fullmatch(r"(\d)\1(\d)\2", addr):
        raise DeviceError(f"Mentor request: expected an address of doubled digits ('0011'), found {addr!r}")
    address = int(addr[0] + addr[2])
    if frame[5] == STX:
        if frame[-2] != ETX:
            raise DeviceError(f"Mentor write: expected ETX before the BCC, found {frame!r}")
        body = frame[6:-1]
        if frame[-1] != bcc(body):
            raise DeviceError(f"Mentor write: checksum: expected BCC 0x{bcc(body):02x}, found 0x{frame[-1]:02x}")
        code, data = body[:4].decode("ascii", "replace"), body[4:-1]
        if not re.fullmatch(r"\d{4}", code) or not 1 <= len(data) <= 5 \
                or not _DATA_RE.match(data.decode("ascii", "replace")):
            raise DeviceError(f"Mentor write: expected 4 parameter digits and 1–5 data characters, found {body!r}")
        return MentorRequest("write", address, f"{code[:2]}.{code[2:]}", bytes(data))
    if len(frame) != 10 or frame[-1] != ENQ:
        raise DeviceError(f"Mentor read: expected EOT addr 4-digit parameter ENQ (10 bytes), found {frame!r}")
    code = frame[5:9].decode("ascii", "replace")
    if not re.fullmatch(r"\d{4}", code):
        raise DeviceError(f"Mentor read: expected 4 parameter digits, found {code!r}")
    return MentorRequest("read", address, f"{code[:2]}.{code[2:]}")


@dataclass(frozen=True)
class TorqueCalibration:
    """Conversion of shaft torque to the drive's torque reference (source: cantilever + torque transducer).

    percent = offset_percent + torque / nm_per_percent.

    Attributes
    ----------
    nm_per_percent : float  torque per percent of rated torque [N m/%]
    offset_percent : float  reference giving zero shaft torque [%]
    limit_percent : float   largest reference the drive accepts, ± [%] (Mentor 04.08: 150)
    """

    nm_per_percent: float = 0.4
    offset_percent: float = 0.0
    limit_percent: float = 150.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.nm_per_percent) and self.nm_per_percent > 0):
            raise ConfigError(f"calibration.nm_per_percent: expected a positive number [N m/%], "
                              f"found {self.nm_per_percent!r}")

    @classmethod
    def fit(cls, torques: list[float], percents: list[float]) -> TorqueCalibration:
        """Least-squares line through (percent, torque) pairs of a calibration run [N m], [%]."""
        if len(torques) != len(percents) or len(torques) < 2:
            raise ConfigError(f"calibration: expected ≥ 2 matching (torque, percent) pairs, found "
                              f"{len(torques)} torques and {len(percents)} percents")
        n = len(torques)
        mp, mt = sum(percents) / n, sum(torques) / n
        spp = sum((p - mp) ** 2 for p in percents)
        if spp == 0:
            raise ConfigError("calibration: expected at least two different percent values, found one")
        slope = sum((p - mp) * (t - mt) for p, t in zip(percents, torques, strict=True)) / spp
        return cls(nm_per_percent=slope, offset_percent=mp - mt / slope)

    def to_percent(self, torque: float) -> float:
        """Torque [N m] → reference [%]; outside ±limit is a DeviceError naming both units."""
        pct = self.offset_percent + torque / self.nm_per_percent
        if not math.isfinite(pct) or abs(pct) > self.limit_percent:
            lim = self.limit_percent * self.nm_per_percent
            raise DeviceError(f"Mentor 04.08 torque reference: expected within ±{self.limit_percent:g} % "
                              f"(±{lim:.3g} N m), found {torque!r} N m = {pct:.4g} %")
        return pct


class MentorDrive(Drive):
    """Mentor II drive in torque mode: torque reference 04.08 [% rated], speed 03.03 [rpm].

    Parameters
    ----------
    port : str                 serial port
    address : int              drive address (source: 1, sent as ``0011``)
    calibration : TorqueCalibration
    baudrate : int             [baud] (source: 9600, 7 data bits, even parity, 1 stop bit)
    timeout : float            deadline of one reply [s]
    retries : int              further attempts after a failed transaction
    reset_parameter : str      parameter written with 1 to reset the drive (*assumed* 10.38)
    framing : str              data bits, parity, stop bits: '7E1' (the drive's ANSI default) or '8N1'
                               (pseudo-terminals refuse 7-bit framing; the virtual rig's port file says '8N1')
    """

    SPEED = "03.03"
    TORQUE = "04.08"

    def __init__(self, port: str, *, address: int = 1, calibration: TorqueCalibration | None = None,
                 baudrate: int = 9600, timeout: float = 0.05, retries: int = 2,
                 reset_parameter: str = "10.38", framing: str = "7E1") -> None:
        if framing not in ("7E1", "8N1"):
            raise ConfigError(f"Mentor framing: expected '7E1' or '8N1', found {framing!r}")
        if not isinstance(retries, int) or retries < 0:
            raise ConfigError(f"Mentor retries: expected an integer ≥ 0, found {retries!r}")
        self.address = address
        self._addr = encode_address(address)
        parameter_code(reset_parameter)
        self.reset_parameter = reset_parameter
        self.calibration = calibration or TorqueCalibration()
        self.retries = retries
        self.counters = DeviceCounters()
        self._link = SerialLink(port, name=f"Mentor II drive {address:02d}", baudrate=baudrate, timeout=timeout,
                                bytesize=serial.SEVENBITS if framing == "7E1" else serial.EIGHTBITS,
                                parity=serial.PARITY_EVEN if framing == "7E1" else serial.PARITY_NONE)

    # -- transactions --------------------------------------------------------------------------------
    def _read_once(self, parameter: str) -> float:
        link = self._link
        link.discard_input()
        link.write(encode_read(self.address, parameter))
        deadline = time.monotonic() + link.timeout
        first = link.read_exact(1, deadline)
        frame = first if first[0] != STX else first + link.read_until(bytes([ETX]), deadline, 16) + \
            link.read_exact(1, deadline)
        return decode_reply(frame, parameter)

    def _write_once(self, frame: bytes, what: str) -> None:
        link = self._link
        link.discard_input()
        link.write(frame)
        ans = link.read_exact(1, time.monotonic() + link.timeout)
        if ans[0] == NAK:
            raise DeviceError(f"Mentor write {what}: expected ACK, found NAK (drive refused the frame)")
        if ans[0] != ACK:
            raise DeviceError(f"Mentor write {what}: expected ACK or NAK, found {ans!r}")

    def read_parameter(self, parameter: str) -> float:
        """Value of ``parameter`` ('MM.PP') in the drive's units, retried on timeout/checksum/garbage."""
        parameter_code(parameter)
        return with_retries(self.counters, self.retries, f"read {parameter}", lambda: self._read_once(parameter))

    def write_parameter(self, parameter: str, value: float, decimals: int = 2) -> None:
        """Write ``value`` to ``parameter`` (1–5 data characters), retried on timeout/NAK."""
        frame = encode_write(self.address, parameter, format_write_data(value, decimals))
        with_retries(self.counters, self.retries, f"write {parameter}",
                     lambda: self._write_once(frame, f"{parameter}={value}"))

    # -- Drive interface ----------------------------------------------------------------------------
    def setup(self) -> None:
        """The source's sequence: 07.14 = 0, 08.20 = 0, reset, 04.08 = 0, 04.12 = 1, 04.13 = 0; then verify."""
        with self._link.patient():
            for par, val in MENTOR_SETUP:
                self.write_parameter(self.reset_parameter if par == "reset" else par, val, 0)
            for par, want in (("04.12", 1.0), ("04.13", 0.0), ("07.14", 0.0), ("08.20", 0.0)):
                got = self.read_parameter(par)
                if got != want:
                    raise DeviceError(f"Mentor set-up: expected {par} = {want:g} after writing it, found {got:g}")

    def read_speed(self) -> float:
        """Shaft speed from 03.03 [rad/s]."""
        return self.read_parameter(self.SPEED) * (2.0 * math.pi / 60.0)

    def write_torque(self, torque: float) -> None:
        """Torque reference [N m] → 04.08 [%] through the calibration (out of range is a DeviceError)."""
        self.write_parameter(self.TORQUE, self.calibration.to_percent(_check_value(torque, "torque")), 2)

    def close(self) -> None:
        self._link.close()
