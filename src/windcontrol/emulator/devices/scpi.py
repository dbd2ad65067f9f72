"""SCPI RMS meters over RS-232 (SPEC §6): Tektronix TPS2024 and GW Instek GDS-820C oscilloscopes.

Replies are parsed strictly: exactly one bare number in decimal or scientific notation and the line feed — a
header (``:MEASU:IMM:VAL 1.2``), a unit, two values or an empty line is a DeviceError. The Tektronix answers
9.9E37 when it cannot measure; that is a DeviceError too, never a measurement (the source substituted zero).
"""

from __future__ import annotations

import logging
import re
import time

from windcontrol.emulator.devices.base import DeviceCounters, Meter, SerialLink, with_retries
from windcontrol.errors import ConfigError, DeviceError

__all__ = ["parse_scpi_number", "ScpiMeter", "TektronixTPS2024", "GwInstekGDS820C", "SCPI_ERROR_VALUE"]

log = logging.getLogger(__name__)

SCPI_ERROR_VALUE = 9.9e37
_NUMBER_RE = re.compile(rb"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")


def parse_scpi_number(reply: bytes, what: str = "SCPI reply") -> float:
    """One number from a reply line (``b"2.345E0\\n"``); every other form is a DeviceError.

    Parameters
    ----------
    reply : bytes  the line including its LF terminator (a CR before it is allowed)
    what : str     the query, for messages
    """
    if not reply.endswith(b"\n"):
        raise DeviceError(f"{what}: expected a line ending in LF, found {reply[:40]!r}")
    body = reply[:-1]
    if body.endswith(b"\r"):
        body = body[:-1]
    if not _NUMBER_RE.fullmatch(body):
        raise DeviceError(f"{what}: expected one bare number (e.g. 2.345E0, headers off), found {body[:40]!r}")
    value = float(body)
    if abs(value) >= 0.99 * SCPI_ERROR_VALUE:
        raise DeviceError(f"{what}: expected a measurement, found the instrument's error value {body.decode()!r}")
    return value


class ScpiMeter(Meter):
    """A line-oriented SCPI instrument returning one number per query.

    Parameters
    ----------
    port : str         serial port
    scale : float      SI units per instrument unit (e.g. a current probe's [A/V]); 1 for direct readings
    baudrate : int     [baud]
    timeout : float    deadline of one reply [s]
    retries : int      further attempts after a failed query
    """

    name = "SCPI meter"
    identity = b""
    setup_commands: tuple[bytes, ...] = ()
    query = b""

    def __init__(self, port: str, *, scale: float = 1.0, baudrate: int = 9600, timeout: float = 0.05,
                 retries: int = 2) -> None:
        if not isinstance(retries, int) or retries < 0:
            raise ConfigError(f"{self.name} retries: expected an integer ≥ 0, found {retries!r}")
        if not scale > 0:
            raise ConfigError(f"{self.name} scale: expected a positive factor, found {scale!r}")
        self.scale = float(scale)
        self.retries = retries
        self.counters = DeviceCounters()
        self._link = SerialLink(port, name=self.name, baudrate=baudrate, timeout=timeout)

    def _line(self, command: bytes) -> bytes:
        link = self._link
        link.discard_input()
        link.write(command + b"\n")
        return link.read_until(b"\n", time.monotonic() + link.timeout)

    def setup(self) -> None:
        """Check ``*IDN?`` names the expected instrument, then send the measurement set-up."""
        with self._link.patient():
            idn = with_retries(self.counters, self.retries, "*IDN?", lambda: self._line(b"*IDN?"))
        if self.identity not in idn.upper():
            raise DeviceError(f"{self.name}: *IDN?: expected an identity containing {self.identity.decode()!r}, "
                              f"found {idn.strip()[:60]!r}")
        for cmd in self.setup_commands:
            self._link.write(cmd + b"\n")

    def read(self) -> float:
        """One measurement [V] or [A] (scaled); 9.9E37 and malformed replies raise DeviceError."""
        what = f"{self.name} {self.query.decode()}"
        return self.scale * with_retries(self.counters, self.retries, what,
                                         lambda: parse_scpi_number(self._line(self.query), what))

    def close(self) -> None:
        self._link.close()


class TektronixTPS2024(ScpiMeter):
    """Tektronix TPS2024: immediate cycle-RMS measurement of a channel (``MEASU:IMM:VAL?``)."""

    name = "Tektronix TPS2024"
    identity = b"TPS 2024"

    def __init__(self, port: str, *, channel: int = 1, scale: float = 1.0, baudrate: int = 9600,
                 timeout: float = 0.05, retries: int = 2) -> None:
        if channel not in (1, 2, 3, 4):
            raise ConfigError(f"{self.name} channel: expected 1–4, found {channel!r}")
        super().__init__(port, scale=scale, baudrate=baudrate, timeout=timeout, retries=retries)
        self.setup_commands = (b"HEADER OFF", f"MEASU:IMM:SOU CH{channel}".encode(), b"MEASU:IMM:TYP CRMS")
        self.query = b"MEASU:IMM:VAL?"


class GwInstekGDS820C(ScpiMeter):
    """GW Instek GDS-820C: RMS voltage of the measurement source (``:MEAS:VRMS?``)."""

    name = "GW Instek GDS-820C"
    identity = b"GDS-820C"

    def __init__(self, port: str, *, channel: int = 1, scale: float = 1.0, baudrate: int = 9600,
                 timeout: float = 0.05, retries: int = 2) -> None:
        if channel not in (1, 2):
            raise ConfigError(f"{self.name} channel: expected 1 or 2, found {channel!r}")
        super().__init__(port, scale=scale, baudrate=baudrate, timeout=timeout, retries=retries)
        self.setup_commands = (f":MEAS:SOUR {channel}".encode(),)
        self.query = b":MEAS:VRMS?"
