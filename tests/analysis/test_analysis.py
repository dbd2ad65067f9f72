import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from windcontrol.analysis import aep, damage_equivalent_load, lifetime_del, rainflow_cycles, weibull_pdf
from windcontrol.errors import DataError


def test_astm_e1049_example():
    """ASTM E1049-85 §5.4.4 example: -2 1 -3 5 -1 3 -4 4 -2 → ranges 3 (½), 4 (1½), 6 (½), 8 (1), 9 (½)."""
    c = rainflow_cycles([-2, 1, -3, 5, -1, 3, -4, 4, -2])
    table = {}
    for r, n in zip(c.ranges, c.counts, strict=True):
        table[r] = table.get(r, 0) + n
    assert table == {3.0: 0.5, 4.0: 1.5, 6.0: 0.5, 8.0: 1.0, 9.0: 0.5}


def test_del_of_a_sine_is_analytic():
    """N full cycles of amplitude A: DEL = 2A (N/N_eq)^(1/m) (two half cycles at the ends count as one)."""
    n, amp, m = 200, 3.0, 4.0
    t = np.linspace(0, n, 40 * n + 1)
    x = amp * np.sin(2 * np.pi * t)
    assert_allclose(damage_equivalent_load(x, m, n_eq=50.0), 2 * amp * (n / 50.0) ** (1 / m), rtol=1e-3)
    assert_allclose(damage_equivalent_load(x, m, duration=100.0), 2 * amp * (n / 100.0) ** (1 / m), rtol=1e-3)


def test_lifetime_del_weighting():
    assert_allclose(lifetime_del([1.0, 2.0], [1.0, 1.0], 3.0), ((1 + 8) / 2) ** (1 / 3))
    with pytest.raises(DataError, match="weights"):
        lifetime_del([1.0], [-1.0], 3.0)


def test_aep_against_analytic_rayleigh():
    """P = a V³ for all V under Rayleigh of mean V̄: E[V³] = c³ Γ(2.5), c = 2V̄/√π."""
    a, vm = 100.0, 7.0
    v = np.linspace(0.0, 60.0, 3001)
    c = 2 * vm / math.sqrt(math.pi)
    expected = 8766 * 3600 * a * c**3 * math.gamma(2.5)
    assert_allclose(aep(v, a * v**3, vm, n_points=20001), expected, rtol=1e-5)
    # constant power between cut-in and cut-out: P · hours · (F(out) − F(in))
    e = aep([3.0, 25.0], [1e6, 1e6], vm)
    prob = math.exp(-((3 / c) ** 2)) - math.exp(-((25 / c) ** 2))
    assert_allclose(e, 1e6 * 8766 * 3600 * prob, rtol=1e-6)


def test_weibull_normalised():
    v = np.linspace(0, 80, 40001)
    assert_allclose(np.trapezoid(weibull_pdf(v, 2.3, 9.0), v), 1.0, rtol=1e-6)


def test_bad_input():
    with pytest.raises(DataError, match="expected finite samples"):
        damage_equivalent_load([1.0, np.nan, 2.0], 3.0, n_eq=1.0)
    with pytest.raises(DataError, match="m: expected a positive S-N slope"):
        damage_equivalent_load([1.0, 2.0], -3.0, n_eq=1.0)
    with pytest.raises(DataError, match="n_eq or duration"):
        damage_equivalent_load([1.0, 2.0], 3.0)
    with pytest.raises(DataError, match="strictly increasing"):
        aep([5.0, 4.0], [1.0, 2.0], 7.0)
