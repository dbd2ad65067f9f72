"""Operator page of the emulator: FastAPI + websockets + static JS (plotly.js served from the plotly wheel)."""

from windcontrol.emulator.dashboard.app import TelemetryHub, create_app

__all__ = ["TelemetryHub", "create_app"]
