"""Cumulative integration baselines of the thesis: trapezoidal and repeated triangles.

``cumulative_triangles`` follows the thesis's ``IntTriang`` / ``IterIntTriang``
(Listing A.4): every sample interval is split into n + 2 points with the signal
linearly interpolated, the interval area is the sum of triangles fanned from
a fixed apex on the axis at the middle point, the cumulative areas sit at the
interval midpoints and are mapped back onto the sample times with pchip
(extrapolating at both ends).

The listing does not give ``AreaTriangulo``; :class:`TriangleArea` offers the
three readings of it:

- ``SIGNED`` (default): every triangle traversed the same way round the
  boundary, so signed areas add to the signed area under the interpolated
  segment (equal to the trapezoid on that interval).
- ``UNSIGNED``: absolute triangle areas; right for positive signals but it
  integrates ``|y|``, so a negative acceleration still adds velocity.
- ``LISTING``: a signed shoelace area over the listing's literal vertex
  orders; the final triangle is traversed the other way round and even a
  constant comes out at 5/11 of its integral.

``cumulative_triangles_pchip`` is the better-founded variant: the sub-points
come from a pchip interpolant of the whole signal (not a straight line) and
cumulative areas are kept at the interval ends, so there is no half-sample
shift and no re-sampling error.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import Enum

import numpy as np

from .errors import IntegrationInputError

__all__ = [
    'TRIANGLE_POINTS',
    'TriangleArea',
    'cumulative_trapezoid',
    'cumulative_triangles',
    'cumulative_triangles_pchip',
    'interval_triangle_areas',
]

TRIANGLE_POINTS = 10
"""The thesis's n: intermediate points per interval (n + 2 points in all)."""
BLOCK_INTERVALS = 65536
"""intervals whose sub-points the triangle integrals hold at a time"""


class TriangleArea(str, Enum):
    SIGNED = 'signed'
    UNSIGNED = 'unsigned'
    LISTING = 'listing'


def _check_xy(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.ndim != 1:
        raise IntegrationInputError(f'x must be one-dimensional, got shape {x.shape}')
    if y.shape[0] != x.shape[0]:
        raise IntegrationInputError(
            f'x and y must have the same length (x has {x.shape[0]}, y has {y.shape[0]})')
    if x.shape[0] < 3:
        raise IntegrationInputError(f'at least 3 samples are needed, got {x.shape[0]}')
    return x, y


def cumulative_trapezoid(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """MATLAB ``cumtrapz(x, y)`` along the first axis: starts at 0, same length as ``x``."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.shape[0] != x.shape[0]:
        raise IntegrationInputError(
            f'x and y must have the same length (x has {x.shape[0]}, y has {y.shape[0]})')
    # scipy.integrate.cumulative_trapezoid(y, x, axis=0, initial=0)'s sum, term for term (the same bits):
    # importing scipy.integrate costs a process 0.3 s, a tenth of a whole compare
    dx = np.diff(x).reshape((-1,) + (1,) * (y.ndim - 1))
    steps = np.cumsum(dx * (y[1:] + y[:-1]) / 2.0, axis=0)
    return np.concatenate([np.zeros((1,) + y.shape[1:]), steps], axis=0)


def _signed_area(ax, ay, bx, by, cx, cy):
    return 0.5 * ((bx - ax) * (cy - ay) - (cx - ax) * (by - ay))


def _subdivide(x: np.ndarray, n: int) -> np.ndarray:
    """(intervals, n + 2) abscissae equally spaced across each interval, ends included."""
    frac = np.linspace(0.0, 1.0, n + 2)
    return x[:-1, None] + frac[None, :] * np.diff(x)[:, None]


def _fan_areas(xs: np.ndarray, ys: np.ndarray, area: TriangleArea) -> np.ndarray:
    """Area of each interval from its sub-points (xs, ys: (intervals, n + 2) or with trailing axes)."""
    n_points = xs.shape[1]
    apex = int(round(n_points / 2)) - 1  # MATLAB's round((n+2)/2), 1-based
    xm = xs[:, apex]
    x1, xe = xs[:, 0], xs[:, -1]
    if ys.ndim == 3:
        xm, x1, xe = xm[:, None], x1[:, None], xe[:, None]
        xs = xs[:, :, None]
    y1, ye = ys[:, 0], ys[:, -1]
    xk, xk1 = xs[:, :-1], xs[:, 1:]
    yk, yk1 = ys[:, :-1], ys[:, 1:]
    xm_k = xm[:, None]
    if area is TriangleArea.SIGNED:
        first = _signed_area(xm, 0.0, x1, 0.0, x1, y1)
        middle = _signed_area(xm_k, 0.0, xk, yk, xk1, yk1).sum(axis=1)
        last = _signed_area(xm, 0.0, xe, ye, xe, 0.0)
        return -(first + middle + last)
    first = _signed_area(x1, 0.0, xm, 0.0, x1, y1)
    middle = _signed_area(xk, yk, xm_k, 0.0, xk1, yk1)
    last = _signed_area(xe, 0.0, xm, 0.0, xe, ye)
    if area is TriangleArea.UNSIGNED:
        return np.abs(first) + np.abs(middle).sum(axis=1) + np.abs(last)
    return first + middle.sum(axis=1) + last


def _areas_by_block(x: np.ndarray, y: np.ndarray, areas_of: Callable[[np.ndarray, np.ndarray], np.ndarray]
                    ) -> np.ndarray:
    """Each interval's area, :data:`BLOCK_INTERVALS` intervals at a time (``areas_of``: the areas of the intervals
    between consecutive samples of ``x``, ``y``): each interval's sub-points and area are its own, so a block at a
    time gives the same numbers with flat memory (an hour at 1 kHz, all at once, was gigabytes of sub-points)."""
    out = np.empty((x.shape[0] - 1,) + y.shape[1:])
    for start in range(0, out.shape[0], BLOCK_INTERVALS):
        stop = min(start + BLOCK_INTERVALS, out.shape[0])
        out[start:stop] = areas_of(x[start:stop + 1], y[start:stop + 1])
    return out


def _straight_areas(x: np.ndarray, y: np.ndarray, n: int, area: TriangleArea) -> np.ndarray:
    xs = _subdivide(x, n)
    frac = np.linspace(0.0, 1.0, n + 2)
    if y.ndim == 1:
        ys = y[:-1, None] + frac[None, :] * np.diff(y)[:, None]
    else:
        ys = y[:-1, None, :] + frac[None, :, None] * np.diff(y, axis=0)[:, None, :]
    return _fan_areas(xs, ys, area)


def interval_triangle_areas(x: np.ndarray, y: np.ndarray, n: int = TRIANGLE_POINTS,
                            area: TriangleArea | str = TriangleArea.SIGNED) -> np.ndarray:
    """``IterIntTriang`` for every interval at once: the area of each [x_i, x_i+1]."""
    x, y = _check_xy(x, y)
    if n < 1:
        raise IntegrationInputError(f'n must be positive, got {n}')
    kind = TriangleArea(area)
    return _areas_by_block(x, y, lambda xb, yb: _straight_areas(xb, yb, n, kind))


def cumulative_triangles(x: np.ndarray, y: np.ndarray, n: int = TRIANGLE_POINTS,
                         area: TriangleArea | str = TriangleArea.SIGNED) -> np.ndarray:
    """The thesis's ``IntTriang(x, y)``: cumulative triangle integral at the sample times.

    The cumulative value of interval i sits at its midpoint; pchip maps those
    back onto ``x`` (extrapolating at both ends), so the first value is not
    exactly 0 and the curve lags by about half a sample.
    """
    x, y = _check_xy(x, y)
    cumulative = np.cumsum(interval_triangle_areas(x, y, n, area), axis=0)
    midpoints = x[:-1] + 0.5 * np.diff(x)
    steps = np.diff(midpoints)
    if steps.size and not np.all(steps > 0):
        i = int(np.flatnonzero(~(steps > 0))[0])
        raise IntegrationInputError(f'x: samples {i}..{i + 2} (at {x[i]!r}) are closer together than the float '
                                    'resolution of their time allows; the interval midpoints coincide')
    if not np.all(np.isfinite(cumulative)):
        raise IntegrationInputError('y: the cumulative integral overflows (values too large to integrate)')
    from scipy.interpolate import PchipInterpolator  # on first use: compare imports it beside the filter

    return PchipInterpolator(midpoints, cumulative, axis=0, extrapolate=True)(x)


def cumulative_triangles_pchip(x: np.ndarray, y: np.ndarray, n: int = TRIANGLE_POINTS) -> np.ndarray:
    """Repeated triangles over a pchip interpolant, accumulated at the interval ends (starts at 0)."""
    x, y = _check_xy(x, y)
    from scipy.interpolate import PchipInterpolator

    interpolant = PchipInterpolator(x, y, axis=0)

    def pchip_areas(xb: np.ndarray, _yb: np.ndarray) -> np.ndarray:
        xs = _subdivide(xb, n)
        return _fan_areas(xs, interpolant(xs), TriangleArea.SIGNED)

    areas = _areas_by_block(x, y, pchip_areas)
    out = np.zeros_like(y, dtype=float)
    out[1:] = np.cumsum(areas, axis=0)
    return out
