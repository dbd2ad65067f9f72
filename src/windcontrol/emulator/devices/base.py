"""Device interfaces of the emulator and the serial link they share.

The loop talks only to :class:`Drive` and :class:`Meter`; a new drive (e.g. Modbus RTU) is one more subclass.
:class:`SerialLink` wraps pyserial with explicit timeouts: every read has a deadline, stale bytes from an answer
that came too late are discarded before each request, and every failure is a :class:`~windcontrol.errors.DeviceError`.
"""

from __future__ import annotations

import contextlib
import logging
import os
import select
import termios
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TypeVar

import serial

from windcontrol.errors import ConfigError, DeviceError

__all__ = ["Drive", "Meter", "SerialLink", "DeviceCounters", "with_retries"]

log = logging.getLogger(__name__)

T = TypeVar("T")


class DeviceCounters:
    """Error counters of one device (read by the loop's status and the dashboard).

    Attributes
    ----------
    requests, timeouts, checksum_errors, naks, parse_errors, retries : int
    """

    __slots__ = ("requests", "timeouts", "checksum_errors", "naks", "parse_errors", "retries")

    def __init__(self) -> None:
        self.requests = 0
        self.timeouts = 0
        self.checksum_errors = 0
        self.naks = 0
        self.parse_errors = 0
        self.retries = 0

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict."""
        return {k: getattr(self, k) for k in self.__slots__}

    def count(self, exc: DeviceError) -> None:
        """Count one failed attempt by its kind (timeout, checksum, NAK, anything else = parse error)."""
        text = str(exc)
        if "timeout" in text:
            self.timeouts += 1
        elif "checksum" in text:
            self.checksum_errors += 1
        elif "NAK" in text:
            self.naks += 1
        else:
            self.parse_errors += 1


def with_retries(counters: DeviceCounters, retries: int, what: str, once: Callable[[], T]) -> T:
    """``once()`` tried up to ``retries + 1`` times; every attempt and failure is counted in ``counters``.

    Raises
    ------
    DeviceError
        The last attempt's error, with the number of attempts appended.
    """
    last: DeviceError | None = None
    for attempt in range(retries + 1):
        counters.requests += 1
        if attempt:
            counters.retries += 1
        try:
            return once()
        except DeviceError as exc:
            counters.count(exc)
            last = exc
            log.debug("%s attempt %d failed: %s", what, attempt + 1, exc)
    raise DeviceError(f"{last} (after {retries + 1} attempts)") from last


class SerialLink:
    """One serial port opened with explicit timeouts.

    Parameters
    ----------
    port : str
        Device path (``/dev/ttyUSB0``, a pseudo-terminal ``/dev/pts/N``).
    name : str
        Device name used in error messages.
    baudrate : int
        Line rate [baud].
    timeout : float
        Deadline of one reply [s].
    bytesize, parity, stopbits
        Character framing (pyserial constants).
    """

    def __init__(self, port: str, *, name: str, baudrate: int = 9600, timeout: float = 0.05,
                 bytesize: int = serial.EIGHTBITS, parity: str = serial.PARITY_NONE,
                 stopbits: float = serial.STOPBITS_ONE) -> None:
        if not (timeout > 0):
            raise ConfigError(f"{name}: timeout: expected a positive number of seconds, found {timeout!r}")
        if not os.path.exists(port):
            raise DeviceError(f"{name}: expected a serial port at {port!r}, found no such device")
        self.name = name
        self.port = port
        self.timeout = float(timeout)
        try:
            self._ser = serial.Serial(port, baudrate=baudrate, bytesize=bytesize, parity=parity, stopbits=stopbits,
                                      timeout=self.timeout, write_timeout=self.timeout, xonxoff=False,
                                      rtscts=False, dsrdtr=False, exclusive=True)
        except (serial.SerialException, ValueError, OSError, termios.error) as exc:
            raise DeviceError(f"{name}: cannot open serial port {port!r} ({exc})") from exc
        self._fd = self._ser.fileno()
        self._rx = bytearray()

    @contextlib.contextmanager
    def patient(self, timeout: float = 0.25):
        """Within the block replies may take up to ``max(timeout, self.timeout)`` [s] (set-up, first contact)."""
        saved = self.timeout
        self.timeout = max(timeout, saved)
        try:
            yield self
        finally:
            self.timeout = saved

    def discard_input(self) -> None:
        """Drop bytes already received (a late answer to an earlier request)."""
        self._rx.clear()
        try:
            self._ser.reset_input_buffer()
        except (serial.SerialException, OSError, termios.error) as exc:
            raise DeviceError(f"{self.name}: port {self.port!r} failed ({exc})") from exc

    def write(self, data: bytes) -> None:
        """Send ``data``; a write timeout or port error is a DeviceError."""
        try:
            n = self._ser.write(data)
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"{self.name}: write to {self.port!r} failed ({exc})") from exc
        if n != len(data):
            raise DeviceError(f"{self.name}: expected to write {len(data)} bytes, wrote {n}")

    def _fill(self, deadline: float, want: int) -> None:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise TimeoutError
        try:
            ready, _, _ = select.select([self._fd], [], [], remaining)
            if ready:
                self._rx += os.read(self._fd, max(want, 4096))
        except OSError as exc:
            raise DeviceError(f"{self.name}: read from {self.port!r} failed ({exc})") from exc

    def read_exact(self, n: int, deadline: float) -> bytes:
        """Read exactly ``n`` bytes before the monotonic ``deadline`` [s] or raise DeviceError (timeout).

        Reads go through ``select`` on the port's descriptor (changing pyserial's ``timeout`` per call would
        reprogram the terminal with ``tcsetattr`` on every read); bytes read beyond the request are kept.
        """
        while len(self._rx) < n:
            try:
                self._fill(deadline, n - len(self._rx))
            except TimeoutError:
                raise DeviceError(f"{self.name}: timeout: expected {n} bytes within {self.timeout * 1e3:.1f} ms, "
                                  f"found {len(self._rx)} ({bytes(self._rx[:40])!r})") from None
        out = bytes(self._rx[:n])
        del self._rx[:n]
        return out

    def read_until(self, terminator: bytes, deadline: float, max_len: int = 256) -> bytes:
        """Read up to and including ``terminator`` before ``deadline`` [s] (monotonic) or raise DeviceError."""
        while (i := self._rx.find(terminator)) < 0:
            if len(self._rx) > max_len:
                raise DeviceError(f"{self.name}: expected a reply ending in {terminator!r} within {max_len} bytes, "
                                  f"found {bytes(self._rx[:40])!r}…")
            try:
                self._fill(deadline, 1)
            except TimeoutError:
                raise DeviceError(f"{self.name}: timeout: expected a reply ending in {terminator!r} within "
                                  f"{self.timeout * 1e3:.1f} ms, found {bytes(self._rx[:40])!r}") from None
        out = bytes(self._rx[:i + len(terminator)])
        del self._rx[:i + len(terminator)]
        return out

    def close(self) -> None:
        """Close the port (idempotent)."""
        try:
            self._ser.close()
        except (serial.SerialException, OSError) as exc:
            log.warning("%s: closing %s failed: %s", self.name, self.port, exc)


class Drive(ABC):
    """A torque-controlled drive: the prime mover of the rig."""

    counters: DeviceCounters

    @abstractmethod
    def setup(self) -> None:
        """Put the drive under serial torque control (raise DeviceError if it refuses)."""

    @abstractmethod
    def read_speed(self) -> float:
        """Shaft speed [rad/s]."""

    @abstractmethod
    def write_torque(self, torque: float) -> None:
        """Torque reference [N m] (the drive's calibration converts it to its own units)."""

    @abstractmethod
    def close(self) -> None:
        """Release the port."""


class Meter(ABC):
    """An instrument that returns one measurement per request (an RMS voltage or current)."""

    counters: DeviceCounters

    @abstractmethod
    def setup(self) -> None:
        """Configure the measurement (raise DeviceError if the instrument is not the expected one)."""

    @abstractmethod
    def read(self) -> float:
        """One measurement in SI units ([V] or [A])."""

    @abstractmethod
    def close(self) -> None:
        """Release the port."""
