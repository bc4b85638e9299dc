from __future__ import annotations

import numpy as np
import pytest

from imu_velocity.errors import IntegrationInputError
from imu_velocity.integration import (
    TriangleArea,
    cumulative_trapezoid,
    cumulative_triangles,
    cumulative_triangles_pchip,
    interval_triangle_areas,
)


def reference_iter_int_triang(xn, yn, n, area):
    """Straight transcription of the thesis's IterIntTriang, one interval, with a chosen AreaTriangulo."""
    x = np.interp(np.arange(1, n + 3), [1, n + 2], xn)
    y = np.interp(x, xn, yn)
    i = int(round((n + 2) / 2)) - 1

    def tri(px, py):
        s = 0.5 * ((px[1] - px[0]) * (py[2] - py[0]) - (px[2] - px[0]) * (py[1] - py[0]))
        return abs(s) if area == 'unsigned' else s

    if area == 'signed':  # apex first, same way round for every triangle
        total = tri([x[i], x[0], x[0]], [0, 0, y[0]])
        for k in range(n + 1):
            total += tri([x[i], x[k], x[k + 1]], [0, y[k], y[k + 1]])
        total += tri([x[i], x[-1], x[-1]], [0, y[-1], 0])
        return -total
    a0 = tri([x[0], x[i], x[0]], [0, 0, y[0]])
    af = tri([x[-1], x[i], x[-1]], [0, 0, y[-1]])
    ak = sum(tri([x[k], x[i], x[k + 1]], [y[k], 0, y[k + 1]]) for k in range(n + 1))
    return a0 + ak + af


def test_trapezoid_constant_acceleration_closed_form():
    t = np.linspace(0.0, 10.0, 1001)
    v = cumulative_trapezoid(t, np.full_like(t, 2.0))
    p = cumulative_trapezoid(t, v)
    assert v[0] == 0.0
    np.testing.assert_allclose(v, 2.0 * t, atol=1e-12)
    np.testing.assert_allclose(p, t**2, atol=1e-3)


def test_trapezoid_sine_matches_cosine():
    t = np.linspace(0.0, 2 * np.pi, 2001)
    np.testing.assert_allclose(cumulative_trapezoid(t, np.sin(t)), 1 - np.cos(t), atol=1e-5)


@pytest.mark.parametrize('area', ['signed', 'unsigned', 'listing'])
def test_vectorised_areas_match_reference_transcription(area):
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.uniform(0.005, 0.015, 50))
    y = rng.normal(0.0, 2.0, 50)
    fast = interval_triangle_areas(x, y, 10, area)
    slow = [reference_iter_int_triang(x[i:i + 2], y[i:i + 2], 10, area) for i in range(49)]
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-15)


def test_three_area_conventions_on_constant_negative_and_sign_changing_signals():
    t = np.linspace(0.0, 10.0, 1001)
    const = np.full_like(t, 0.5)
    # signed: the true integral, sign included
    assert cumulative_triangles(t, const, area='signed')[-1] == pytest.approx(5.0, abs=0.01)
    assert cumulative_triangles(t, -const, area='signed')[-1] == pytest.approx(-5.0, abs=0.01)
    # unsigned: right for positive signals, but integrates |y|
    assert cumulative_triangles(t, const, area='unsigned')[-1] == pytest.approx(5.0, abs=0.01)
    assert cumulative_triangles(t, -const, area='unsigned')[-1] == pytest.approx(+5.0, abs=0.01)
    # listing: the literal vertex orders give 5/11 of the integral (2.27 for 5)
    assert cumulative_triangles(t, const, area='listing')[-1] == pytest.approx(5.0 * 5 / 11, abs=0.01)
    # sign-changing: sin over a full period integrates to 0 only with signed areas
    s = np.sin(2 * np.pi * t / 10.0)
    assert abs(cumulative_triangles(t, s, area='signed')[-1]) < 1e-2
    assert cumulative_triangles(t, s, area='unsigned')[-1] == pytest.approx(2 * 10 / np.pi, rel=1e-2)


def test_signed_interval_area_equals_trapezoid():
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.uniform(0.01, 0.02, 30))
    y = rng.normal(size=30)
    np.testing.assert_allclose(interval_triangle_areas(x, y), 0.5 * (y[1:] + y[:-1]) * np.diff(x), rtol=1e-12)


def test_midpoint_placement_leads_by_half_a_sample():
    h = 0.1
    t = np.arange(0.0, 10.0, h)
    # ∫1 dt over interval i sits at its midpoint, so reading it back at the sample times gives
    # ∫ from 0 to t + h/2: the curve is half a sample early, the first value h/2 instead of 0
    ramp = cumulative_triangles(t, np.ones_like(t))
    np.testing.assert_allclose(ramp - t, h / 2, atol=1e-9)
    assert cumulative_trapezoid(t, np.ones_like(t))[0] == 0.0
    y = np.cos(t)
    err_tri = np.max(np.abs(cumulative_triangles(t, y) - np.sin(t)))
    err_trap = np.max(np.abs(cumulative_trapezoid(t, y) - np.sin(t)))
    assert err_tri > 10 * err_trap


def test_pchip_variant_is_more_accurate_than_trapezoid_and_listing_triangles():
    t = np.sort(np.random.default_rng(1).uniform(0, 10, 400))
    t[0] = 0.0
    exact = 1 - np.cos(t)
    err = {name: np.max(np.abs(f(t, np.sin(t)) - exact)) for name, f in
           (('trap', cumulative_trapezoid), ('tri', cumulative_triangles), ('pchip', cumulative_triangles_pchip))}
    assert err['pchip'] < err['trap'] / 3
    assert err['pchip'] < err['tri'] / 10


def test_columns_integrate_independently():
    t = np.linspace(0, 1, 101)
    y = np.stack([t, -2 * t], axis=1)
    out = cumulative_triangles_pchip(t, y)
    np.testing.assert_allclose(out[-1], [0.5, -1.0], atol=1e-9)
    np.testing.assert_allclose(cumulative_triangles(t, y)[:, 1], -2 * cumulative_triangles(t, y[:, 0] * 1.0),
                               atol=1e-12)


@pytest.mark.parametrize('func', [cumulative_triangles, cumulative_triangles_pchip])
def test_input_errors_as_in_the_original(func):
    with pytest.raises(IntegrationInputError, match='same length'):
        func(np.arange(5.0), np.arange(4.0))
    with pytest.raises(IntegrationInputError, match='at least 3'):
        func(np.arange(2.0), np.arange(2.0))


def test_area_enum_accepts_names():
    assert TriangleArea('listing') is TriangleArea.LISTING


def test_cumulative_trapezoid_is_scipys_to_the_bit():
    """Written out so that compare need not import scipy.integrate: the same sum, term for term."""
    from scipy.integrate import cumulative_trapezoid as scipy_cumulative

    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.001, 0.02, 500))
    for y in (rng.normal(size=500), rng.normal(size=(500, 2)), rng.normal(size=(500, 3, 2))):
        assert np.array_equal(cumulative_trapezoid(t, y), scipy_cumulative(y, t, axis=0, initial=0))


@pytest.mark.parametrize('func', [cumulative_triangles, cumulative_triangles_pchip])
def test_blocks_of_intervals_give_the_same_bits(func, monkeypatch):
    """The triangle integrals take their intervals a block at a time (flat memory on long drives): any block
    size gives the numbers of one block holding them all, and each kind of area too."""
    import imu_velocity.integration as integration

    rng = np.random.default_rng(3)
    x = np.cumsum(rng.uniform(0.005, 0.015, 5000))
    y = rng.normal(size=(5000, 3))
    whole, column = func(x, y), func(x, y[:, 1])
    areas = {kind: interval_triangle_areas(x, y, area=kind) for kind in TriangleArea}
    for size in (1, 7, 1000, 4999):
        monkeypatch.setattr(integration, 'BLOCK_INTERVALS', size)
        assert np.array_equal(func(x, y), whole)
        assert np.array_equal(func(x, y[:, 1]), column)
        assert all(np.array_equal(interval_triangle_areas(x, y, area=kind), a) for kind, a in areas.items())
