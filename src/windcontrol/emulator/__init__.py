"""Real-time turbine emulator (hardware in the loop, SPEC §6): devices, virtual rig, loop, safety, dashboard.

Names are imported lazily (PEP 562), so that a tool that needs one part (the e-stop CLI needs only the session
helpers) does not load the loop, the dashboard or JAX.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "CompensationPI": "compensation", "FilteredDerivative": "compensation", "StictionKick": "compensation",
    "TorqueLimiter": "compensation", "generator_torque_measured": "compensation", "pmsg_torque": "compensation",
    "Drive": "devices", "GwInstekGDS820C": "devices", "MentorDrive": "devices", "Meter": "devices",
    "TektronixTPS2024": "devices", "TorqueCalibration": "devices", "parse_scpi_number": "devices", "CqCurve": "curve",
    "Emulator": "loop", "EmulatorConfig": "loop", "LoopProcessSpec": "loop", "LoopStats": "loop",
    "build_emulator": "loop", "run_emulator_process": "loop", "start_emulator_process": "loop",
    "steady_state": "reference", "LOAD_BANK": "rig", "RigControl": "rig", "RigParams": "rig", "VirtualRig": "rig",
    "serve_virtual_rig": "rig", "SafetyLimits": "safety", "SafetyMonitor": "safety", "TripRecord": "safety",
}

__all__ = list(_WHERE)


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(f"windcontrol.emulator.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'windcontrol.emulator' has no attribute {name!r}")
