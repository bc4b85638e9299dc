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

from enum import Enum

import numpy as np

from .errors import IntegrationInputError
from .pchip import pchip

__all__ = [
    'TRIANGLE_POINTS',
    'RunningIntegral',
    'RunningTrapezoid',
    'RunningTriangles',
    'RunningTrianglesPchip',
    'TriangleArea',
    'cumulative_trapezoid',
    'cumulative_triangles',
    'cumulative_triangles_pchip',
    'fan_areas',
    'interval_triangle_areas',
    'straight_areas',
    'subdivide',
]

TRIANGLE_POINTS = 10
"""The thesis's n: intermediate points per interval (n + 2 points in all)."""
BLOCK_INTERVALS = 65536
"""samples (intervals) the integrals take, and hold the sub-points of, at a time"""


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


def _signed_area(ax, ay, bx, by, cx, cy):
    return 0.5 * ((bx - ax) * (cy - ay) - (cx - ax) * (by - ay))


def subdivide(x: np.ndarray, n: int) -> np.ndarray:
    """(intervals, n + 2) abscissae equally spaced across each interval, ends included."""
    frac = np.linspace(0.0, 1.0, n + 2)
    return x[:-1, None] + frac[None, :] * np.diff(x)[:, None]


def fan_areas(xs: np.ndarray, ys: np.ndarray, area: TriangleArea) -> np.ndarray:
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


def straight_areas(x: np.ndarray, y: np.ndarray, n: int, area: TriangleArea) -> np.ndarray:
    xs = subdivide(x, n)
    frac = np.linspace(0.0, 1.0, n + 2)
    if y.ndim == 1:
        ys = y[:-1, None] + frac[None, :] * np.diff(y)[:, None]
    else:
        ys = y[:-1, None, :] + frac[None, :, None] * np.diff(y, axis=0)[:, None, :]
    return fan_areas(xs, ys, area)


def interval_triangle_areas(x: np.ndarray, y: np.ndarray, n: int = TRIANGLE_POINTS,
                            area: TriangleArea | str = TriangleArea.SIGNED) -> np.ndarray:
    """``IterIntTriang`` for every interval at once: the area of each [x_i, x_i+1] (:data:`BLOCK_INTERVALS`
    intervals' sub-points at a time: each interval's sub-points and area are its own)."""
    x, y = _check_xy(x, y)
    if n < 1:
        raise IntegrationInputError(f'n must be positive, got {n}')
    kind = TriangleArea(area)
    out = np.empty((x.shape[0] - 1,) + y.shape[1:])
    for start in range(0, out.shape[0], BLOCK_INTERVALS):
        stop = min(start + BLOCK_INTERVALS, out.shape[0])
        out[start:stop] = straight_areas(x[start:stop + 1], y[start:stop + 1], n, kind)
    return out


class RunningIntegral:
    """A cumulative integral fed consecutive blocks of samples (:meth:`feed`, then :meth:`finish`), each call
    giving its values at the next samples it can settle: all of them for the trapezoid; for the pchip-based
    ones all but the last :attr:`lookahead` (their pchip derivatives wait for the samples after). An hour at
    1 kHz integrated whole held every intermediate signal and scipy's pchip coefficients of each at once.
    The values are the whole-array integral's to the bit: the areas are the same sums in the same order, and
    pchip's derivatives are local, so a window a sample or two wider than what it settles gives the same ones."""

    lookahead = 0
    """samples after a sample that settle its value"""

    def __init__(self) -> None:
        self._carry: np.ndarray | float = 0.0
        self.fed = 0
        """samples fed so far"""
        self.given = 0
        """values given back so far"""
        self._x: np.ndarray | None = None
        self._y: np.ndarray | None = None
        """the samples still needed"""
        self._first = 0
        """the index of the first of them"""

    def feed(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The next samples (times ``x``, values ``y``); the integral at the next samples it settles."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        self._x = x if self._x is None else np.concatenate([self._x, x])
        self._y = y if self._y is None else np.concatenate([self._y, y])
        self.fed += x.size
        self._took(x.size)
        return self._settle(final=False)

    def finish(self) -> np.ndarray:
        """The end of the samples: the integral at every sample not yet given."""
        if self.fed < 3:
            raise IntegrationInputError(f'at least 3 samples are needed, got {self.fed}')
        return self._settle(final=True)

    def _took(self, new: int) -> None:
        """``new`` samples were just appended to the held ones."""

    def _settle(self, final: bool) -> np.ndarray:
        raise NotImplementedError

    def _nothing(self) -> np.ndarray:
        return np.zeros((0, *self._y.shape[1:]))

    def _accumulate(self, terms: np.ndarray) -> np.ndarray:
        """The running sum through ``terms`` (the same additions, in the same order, as one cumulative sum)."""
        if not terms.shape[0]:
            return terms
        terms = terms.copy()
        terms[0] += self._carry
        out = np.cumsum(terms, axis=0)
        self._carry = out[-1].copy()
        return out

    def _start(self) -> np.ndarray:
        """The integral at the first sample (zero) if it is not yet given, else nothing."""
        return np.zeros((0 if self.given else 1, *self._y.shape[1:]))

    def _let_go(self, before: int) -> None:
        """Forget the held samples before sample ``before``."""
        keep = max(before, self._first) - self._first
        self._x, self._y, self._first = self._x[keep:], self._y[keep:], self._first + keep

    def _held(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """Samples ``start`` to ``stop`` (held)."""
        return self._x[start - self._first:stop - self._first], self._y[start - self._first:stop - self._first]

    def whole(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """All of ``x``, ``y`` fed :data:`BLOCK_INTERVALS` samples at a time: the integral at every sample."""
        x, y = _check_xy(x, y)
        parts = [self.feed(x[a:a + BLOCK_INTERVALS], y[a:a + BLOCK_INTERVALS])
                 for a in range(0, x.shape[0], BLOCK_INTERVALS)]
        return np.concatenate([*parts, self.finish()])


class RunningTrapezoid(RunningIntegral):
    """MATLAB ``cumtrapz(x, y)`` along the first axis (starts at 0), a block at a time: scipy's
    ``cumulative_trapezoid(y, x, axis=0, initial=0)`` term for term, to the bit (importing scipy.integrate
    cost a process 0.3 s, a tenth of a whole compare)."""

    def _settle(self, final: bool) -> np.ndarray:
        if self.fed == self.given:
            return self._nothing()
        x, y = self._held(max(self.given - 1, 0), self.fed)
        dx = np.diff(x).reshape((-1,) + (1,) * (y.ndim - 1))
        out = np.concatenate([self._start(), self._accumulate(dx * (y[1:] + y[:-1]) / 2.0)])
        self.given = self.fed
        self._let_go(self.fed - 1)
        return out


class RunningTrianglesPchip(RunningIntegral):
    """Repeated triangles over a pchip interpolant of the signal, accumulated at the interval ends (starts at
    0), a block at a time: an interval's area waits for the sample after it (pchip's derivative at the
    interval's end needs it)."""

    lookahead = 1

    def __init__(self, n: int = TRIANGLE_POINTS) -> None:
        super().__init__()
        self.n = n

    def _settle(self, final: bool) -> np.ndarray:
        # intervals j0 .. j1 - 1: sample i's value sums the intervals before it
        j0 = max(self.given - 1, 0)
        j1 = self.fed - 1 if final else self.fed - 2
        if j1 <= j0 or self.fed < 3:
            return self._nothing()
        xs = subdivide(self._held(j0, j1 + 1)[0], self.n)
        ys = pchip(*self._held(max(j0 - 1, 0), self.fed), xs)
        out = np.concatenate([self._start(), self._accumulate(fan_areas(xs, ys, TriangleArea.SIGNED))])
        self.given = j1 + 1
        self._let_go(j1 - 1)
        return out


class RunningTriangles(RunningIntegral):
    """The thesis's ``IntTriang`` a block at a time: each interval's area from straight-line sub-points,
    the cumulative areas at the interval midpoints mapped back onto the samples by pchip (extrapolating at
    both ends), so a sample's value waits for the two samples after it."""

    lookahead = 2

    def __init__(self, n: int = TRIANGLE_POINTS, area: TriangleArea | str = TriangleArea.SIGNED) -> None:
        super().__init__()
        if n < 1:
            raise IntegrationInputError(f'n must be positive, got {n}')
        self.n = n
        self.area = TriangleArea(area)
        self._mid = np.zeros(0)
        self._cumulative: np.ndarray | None = None
        self._first_mid = 0
        """the index of the first held midpoint (interval i's midpoint is midpoint i)"""

    def _took(self, new: int) -> None:
        if self.fed < 2:
            return
        first = max(self.fed - new - 1, 0)
        x, y = self._held(first, self.fed)
        mid = x[:-1] + 0.5 * np.diff(x)
        steps = np.diff(np.concatenate([self._mid[-1:], mid]))
        if steps.size and not np.all(steps > 0):
            k = int(np.flatnonzero(~(steps > 0))[0])
            k -= 1 if self._mid.size else 0
            raise IntegrationInputError(f'x: samples {first + k}..{first + k + 2} (at {x[max(k, 0)]!r}) are closer '
                                        'together than the float resolution of their time allows; the interval '
                                        'midpoints coincide')
        cumulative = self._accumulate(straight_areas(x, y, self.n, self.area))
        if not np.all(np.isfinite(cumulative)):
            raise IntegrationInputError('y: the cumulative integral overflows (values too large to integrate)')
        self._mid = np.concatenate([self._mid, mid])
        self._cumulative = cumulative if self._cumulative is None else np.concatenate([self._cumulative, cumulative])

    def _settle(self, final: bool) -> np.ndarray:
        # sample i sits between midpoints i - 1 and i; pchip's derivative at midpoint i needs midpoint i + 1
        # (at the start, its edge derivative at midpoint 0 needs midpoint 2)
        known = self.fed - 1
        end = self.fed if final else known - 1
        if (not final and known < 3) or end <= self.given:
            return self._nothing()
        lo = max(self.given - 2, 0) - self._first_mid
        out = pchip(self._mid[lo:], self._cumulative[lo:], self._held(self.given, end)[0])
        self.given = end
        keep = max(end - 2, 0) - self._first_mid
        self._mid, self._cumulative, self._first_mid = self._mid[keep:], self._cumulative[keep:], self._first_mid + keep
        self._let_go(min(end, self.fed - 1))
        return out


def cumulative_trapezoid(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """MATLAB ``cumtrapz(x, y)`` along the first axis: starts at 0, same length as ``x``
    (:class:`RunningTrapezoid`)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.shape[0] != x.shape[0]:
        raise IntegrationInputError(
            f'x and y must have the same length (x has {x.shape[0]}, y has {y.shape[0]})')
    if x.shape[0] < 2:
        return np.zeros(y.shape)
    integral = RunningTrapezoid()
    return np.concatenate([integral.feed(x[a:a + BLOCK_INTERVALS], y[a:a + BLOCK_INTERVALS])
                           for a in range(0, x.shape[0], BLOCK_INTERVALS)])


def cumulative_triangles(x: np.ndarray, y: np.ndarray, n: int = TRIANGLE_POINTS,
                         area: TriangleArea | str = TriangleArea.SIGNED) -> np.ndarray:
    """The thesis's ``IntTriang(x, y)``: cumulative triangle integral at the sample times
    (:class:`RunningTriangles`).

    The cumulative value of interval i sits at its midpoint; pchip maps those
    back onto ``x`` (extrapolating at both ends), so the first value is not
    exactly 0 and the curve lags by about half a sample.
    """
    return RunningTriangles(n, area).whole(x, y)


def cumulative_triangles_pchip(x: np.ndarray, y: np.ndarray, n: int = TRIANGLE_POINTS) -> np.ndarray:
    """Repeated triangles over a pchip interpolant, accumulated at the interval ends (starts at 0)
    (:class:`RunningTrianglesPchip`)."""
    return RunningTrianglesPchip(n).whole(x, y)
