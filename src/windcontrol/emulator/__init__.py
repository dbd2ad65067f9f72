"""Real-time turbine emulator (hardware in the loop, SPEC §6): devices, virtual rig, loop, safety, dashboard."""

from windcontrol.emulator.compensation import (
    CompensationPI,
    FilteredDerivative,
    StictionKick,
    TorqueLimiter,
    generator_torque_measured,
    pmsg_torque,
)
from windcontrol.emulator.devices import (
    Drive,
    GwInstekGDS820C,
    MentorDrive,
    Meter,
    TektronixTPS2024,
    TorqueCalibration,
    parse_scpi_number,
)
from windcontrol.emulator.loop import (
    CqCurve,
    Emulator,
    EmulatorConfig,
    LoopProcessSpec,
    LoopStats,
    build_emulator,
    run_emulator_process,
    start_emulator_process,
)
from windcontrol.emulator.reference import steady_state
from windcontrol.emulator.rig import LOAD_BANK, RigControl, RigParams, VirtualRig, serve_virtual_rig
from windcontrol.emulator.safety import SafetyLimits, SafetyMonitor, TripRecord

__all__ = ["Drive", "Meter", "MentorDrive", "TorqueCalibration", "TektronixTPS2024", "GwInstekGDS820C",
           "parse_scpi_number", "RigParams", "VirtualRig", "RigControl", "serve_virtual_rig", "LOAD_BANK",
           "EmulatorConfig", "Emulator", "CqCurve", "LoopStats", "LoopProcessSpec", "build_emulator",
           "run_emulator_process", "start_emulator_process", "SafetyLimits", "SafetyMonitor", "TripRecord",
           "CompensationPI", "FilteredDerivative", "StictionKick", "TorqueLimiter", "generator_torque_measured",
           "pmsg_torque", "steady_state"]
