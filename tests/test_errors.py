"""The shared settings check (windcontrol.errors.require_positive)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from windcontrol.errors import ConfigError, require_positive


@dataclass
class _S:
    a: object = 1.0
    b: object = 2


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf"), True, "3", None])
def test_rejects_what_is_not_a_positive_number(value):
    with pytest.raises(ConfigError, match=r"^settings\.b: expected a positive number, found "):
        require_positive(_S(b=value), ("a", "b"), "settings.")


def test_accepts_positive_numbers_and_names_the_first_bad_field():
    require_positive(_S(a=1e-12, b=7), ("a", "b"))
    with pytest.raises(ConfigError, match=r"^a: expected a positive number, found -2"):
        require_positive(_S(a=-2, b=-3), ("a", "b"))
