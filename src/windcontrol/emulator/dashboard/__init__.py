"""Operator page of the emulator: FastAPI + websockets + static JS (plotly.js served from the plotly wheel)."""

from windcontrol.emulator.dashboard.app import RigLoad, TelemetryHub, create_app

__all__ = ["RigLoad", "TelemetryHub", "create_app"]
