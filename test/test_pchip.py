"""The package's PCHIP against scipy's, which it stands in for in the baselines (to the bit)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from imu_velocity.pchip import pchip


@pytest.mark.parametrize('seed', range(6))
def test_pchip_gives_scipys_numbers_to_the_bit(seed):
    rng = np.random.default_rng(seed)
    for trial in range(60):
        n = int(rng.integers(2, 30))
        x = np.cumsum(rng.uniform(1e-3, 1.0, n)) + rng.uniform(-100.0, 100.0)
        y = rng.normal(0.0, 1.0, (n,) if trial % 3 == 0 else (n, 3)) * 10 ** rng.uniform(-3, 3)
        if trial % 4 == 0:
            y[rng.integers(0, n, 3)] = 0.0  # flat pieces and sign changes
        if trial % 5 == 0:
            y = np.cumsum(np.abs(y), axis=0)  # monotonic, as a cumulative integral is
        xs = np.concatenate([x, rng.uniform(x[0] - 2.0, x[-1] + 2.0, 40), [np.nan]])
        if trial % 2:
            xs = xs[-41:-1].reshape(8, 5)  # a grid, as the triangles' sub-points are
        expected = PchipInterpolator(x, y, axis=0, extrapolate=True)(xs)
        np.testing.assert_array_equal(pchip(x, y, xs), expected)


def test_pchip_keeps_monotonic_data_monotonic():
    x = np.arange(6.0)
    y = np.array([0.0, 0.0, 1.0, 1.0, 5.0, 5.0])
    values = pchip(x, y, np.linspace(0.0, 5.0, 200))
    assert np.all(np.diff(values) >= 0.0) and values.min() >= 0.0 and values.max() <= 5.0
