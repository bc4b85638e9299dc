"""PCHIP (piecewise cubic Hermite, shape-preserving) interpolation along the first axis.

The same numbers as ``scipy.interpolate.PchipInterpolator(x, y, axis=0, extrapolate=True)(xs)``, to the
bit (a test holds it to scipy's): the Fritsch–Carlson derivatives with scipy's one-sided, shape-preserving
end slopes, the cubic's coefficients and their evaluation in the same order. Written here because
importing ``scipy.interpolate`` for it costs ``compare`` about half a second and 20 MB of every run
(``bench/offline.py``), for two baselines of the thesis. ROS-free.
"""

from __future__ import annotations

import numpy as np

__all__ = ['pchip']


def _end_slope(h0: np.ndarray, h1: np.ndarray, m0: np.ndarray, m1: np.ndarray) -> np.ndarray:
    """One-sided three-point derivative at an end, kept to the shape of the data."""
    d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    wrong_sign = np.sign(d) != np.sign(m0)
    overshoot = (np.sign(m0) != np.sign(m1)) & (np.abs(d) > 3.0 * np.abs(m0))
    d[wrong_sign] = 0.0
    d[~wrong_sign & overshoot] = 3.0 * m0[~wrong_sign & overshoot]
    return d


def _derivatives(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    h = np.diff(x).reshape((-1,) + (1,) * (y.ndim - 1))
    m = (y[1:] - y[:-1]) / h
    d = np.zeros_like(y)
    if y.shape[0] == 2:
        d[0] = d[1] = m[0]
        return d
    sign = np.sign(m)
    flat = (sign[1:] != sign[:-1]) | (m[1:] == 0) | (m[:-1] == 0)
    w1 = 2 * h[1:] + h[:-1]
    w2 = h[1:] + 2 * h[:-1]
    with np.errstate(divide='ignore', invalid='ignore'):
        harmonic = (w1 / m[:-1] + w2 / m[1:]) / (w1 + w2)
    inner = d[1:-1]
    inner[~flat] = 1.0 / harmonic[~flat]
    d[0] = _end_slope(h[0], h[1], m[0], m[1])
    d[-1] = _end_slope(h[-1], h[-2], m[-1], m[-2])
    return d


def pchip(x: np.ndarray, y: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """The PCHIP interpolant of ``y`` (first axis along the increasing ``x``, at least 2 points) at ``xs``
    (any shape: the result is ``xs.shape + y.shape[1:]``), extrapolated beyond the ends with the end pieces."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    xs = np.asarray(xs, dtype=float)
    if y.ndim == 1:
        return pchip(x, y[:, None], xs)[..., 0]
    d = _derivatives(x, y)
    h = np.diff(x).reshape((-1,) + (1,) * (y.ndim - 1))
    slope = np.diff(y, axis=0) / h
    t = (d[:-1] + d[1:] - 2 * slope) / h
    c0, c1, c2, c3 = t / h, (slope - d[:-1]) / h - t, d[:-1], y[:-1]
    at = xs.ravel()
    piece = np.clip(np.searchsorted(x, at, side='right') - 1, 0, x.size - 2)
    s = (at - x[piece]).reshape((-1,) + (1,) * (y.ndim - 1))
    s2 = s * s
    values = c3[piece] + c2[piece] * s + c1[piece] * s2 + c0[piece] * (s2 * s)
    return values.reshape(xs.shape + y.shape[1:])
