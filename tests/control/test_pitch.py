"""Wind-scheduled PID: gain tables (its design by simulation: tests/tuning/test_pid.py)."""

import numpy as np
import pytest

from windcontrol.control.pitch import PIDGains
from windcontrol.errors import ConfigError


def test_gain_table_validation():
    with pytest.raises(ConfigError, match=r"strictly increasing gain table, found 14 m/s after 16 m/s"):
        PIDGains([12.0, 16.0, 14.0], [1, 1, 1], [1, 1, 1], [0, 0, 0])
    with pytest.raises(ConfigError, match=r"gains.kp: expected finite gains, found nan at 16 m/s"):
        PIDGains([12.0, 16.0], [1, np.nan], [1, 1], [0, 0])
