"""Serial devices of the emulator: the Mentor II drive, the SCPI RMS meters and their interfaces."""

from windcontrol.emulator.devices.base import DeviceCounters, Drive, Meter, SerialLink
from windcontrol.emulator.devices.mentor import MentorDrive, TorqueCalibration
from windcontrol.emulator.devices.scpi import GwInstekGDS820C, TektronixTPS2024, parse_scpi_number

__all__ = ["Drive", "Meter", "SerialLink", "DeviceCounters", "MentorDrive", "TorqueCalibration",
           "TektronixTPS2024", "GwInstekGDS820C", "parse_scpi_number"]
