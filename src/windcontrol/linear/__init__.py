"""Linear models: exact linearisation, trim, state-space objects, c2d/d2c, poles and modes."""

from windcontrol.linear.linearize import TrimResult, linearize, trim
from windcontrol.linear.statespace import ModeTable, StateSpace, c2d, d2c, modes, zeros

__all__ = ["StateSpace", "ModeTable", "TrimResult", "linearize", "trim", "c2d", "d2c", "modes", "zeros"]
