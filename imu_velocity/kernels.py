"""Compiled per-sample loops (numba): the math that runs once per sample for a whole recording.

Each kernel is plain Python over numpy arrays, compiled with ``@njit(cache=True)``. The same
function uncompiled (``kernel.py_func``) is its reference; the tests hold the two, and the readable
filterpy version in :mod:`imu_velocity.kalman`, to 1e-9. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ['accumulate_moments', 'decaying_sum', 'rodrigues', 'thesis_kalman_axes', 'window_push']


@njit(cache=True)
def thesis_kalman_axes(dt: np.ndarray, z: np.ndarray, noise: np.ndarray, density: float, first_sigma: float,
                       max_dt: float, x_axes: np.ndarray, p_axes: np.ndarray, first: bool) -> np.ndarray:
    """The thesis's per-axis [a, v, p] Kalman filter (Listing A.2) over consecutive samples.

    ``dt``: (N,) sample intervals, ``dt[0]`` unused when ``first`` (the recording's first sample is an update
    only, with the measurement std ``first_sigma``); ``z``: (N, axes) accelerations; ``noise``: (N, axes, 4)
    standard normal draws for the listing's w (3) and v (1), or shape (0, 0, 4) for the deterministic filter;
    ``x_axes`` (axes, 3), ``p_axes`` (axes, 3, 3): each axis's state and covariance before these samples,
    updated in place (x0 = 0, P0 = I at the start). Returns (N, axes, 3); the update is filterpy's (Joseph
    form).
    """
    n, axes = z.shape
    out = np.empty((n, axes, 3))
    noisy = noise.shape[0] > 0
    x = np.zeros(3)
    p = np.zeros((3, 3))
    f = np.zeros((3, 3))
    m = np.zeros((3, 3))
    w = np.zeros(3)
    k = np.zeros(3)
    for j in range(axes):
        x[:] = x_axes[j]
        p[:, :] = p_axes[j]
        for i in range(n):
            r = first_sigma * first_sigma
            v_draw = 0.0
            if i > 0 or not first:
                d = min(dt[i], max_dt)
                sigma = density * np.sqrt(d)
                w[0], w[1], w[2] = sigma, sigma * d, sigma * d * d / 2.0
                # F = [[1, 0, 0], [d, 1, 0], [d^2/2, d, 1]]
                f[0, 0], f[1, 0], f[1, 1], f[2, 0], f[2, 1], f[2, 2] = 1.0, d, 1.0, d * d / 2.0, d, 1.0
                x2 = f[2, 0] * x[0] + d * x[1] + x[2]
                x[1] = d * x[0] + x[1]
                x[2] = x2
                _sandwich(f, p, m)
                for a in range(3):
                    for b in range(3):
                        p[a, b] += w[a] * w[b] * d
                r = sigma * sigma
                if noisy:
                    for a in range(3):
                        x[a] += noise[i, j, a] * w[a]
                    v_draw = noise[i, j, 3] * sigma
            # update with H = [1, 0, 0], Joseph form: P = (I - K H) P (I - K H)^T + K R K^T
            s = p[0, 0] + r
            for a in range(3):
                k[a] = p[a, 0] / s
            y = z[i, j] - v_draw - x[0]
            for a in range(3):
                x[a] += k[a] * y
            f[:, :] = 0.0
            for a in range(3):
                f[a, a] = 1.0
                f[a, 0] -= k[a]
            _sandwich(f, p, m)
            for a in range(3):
                for b in range(3):
                    p[a, b] += k[a] * r * k[b]
            out[i, j, 0], out[i, j, 1], out[i, j, 2] = x[0], x[1], x[2]
        x_axes[j] = x
        p_axes[j] = p
    return out


@njit(cache=True)
def _sandwich(f: np.ndarray, p: np.ndarray, scratch: np.ndarray) -> None:
    """p = f p f^T in place (3x3), through ``scratch``."""
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for c in range(3):
                acc += f[a, c] * p[c, b]
            scratch[a, b] = acc
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for c in range(3):
                acc += scratch[a, c] * f[b, c]
            p[a, b] = acc


@njit(cache=True)
def decaying_sum(decay: np.ndarray, kicks: np.ndarray, first: float) -> np.ndarray:
    """``out[0] = first``, ``out[k] = decay[k] out[k-1] + kicks[k]``: a first-order process whose memory
    changes from step to step (the simulator's hill profile over an uneven distance grid)."""
    out = np.empty(decay.size)
    if decay.size == 0:
        return out
    out[0] = first
    for k in range(1, decay.size):
        out[k] = decay[k] * out[k - 1] + kicks[k]
    return out


@njit(cache=True)
def accumulate_moments(sums: np.ndarray, squares: np.ndarray, accel: np.ndarray, gyro: np.ndarray) -> None:
    """One sample into running sums and sums of squares of the rows [accel xyz, gyro xyz, |accel|]
    (:class:`imu_velocity.calibration.RunningMoments`)."""
    for i in range(3):
        sums[i] += accel[i]
        squares[i] += accel[i] * accel[i]
        sums[3 + i] += gyro[i]
        squares[3 + i] += gyro[i] * gyro[i]
    norm = math.sqrt(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2])
    sums[6] += norm
    squares[6] += norm * norm


@njit(cache=True)
def rodrigues(x: float, y: float, z: float, out: np.ndarray) -> None:
    """``out`` = the rotation matrix of the rotation vector (x, y, z) (Rodrigues' formula)."""
    angle2 = x * x + y * y + z * z
    if angle2 < 1e-16:
        a, b = 1.0, 0.5
    else:
        angle = math.sqrt(angle2)
        a = math.sin(angle) / angle
        b = (1.0 - math.cos(angle)) / angle2
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    out[0, 0], out[0, 1], out[0, 2] = 1.0 - b * (yy + zz), b * xy - a * z, b * xz + a * y
    out[1, 0], out[1, 1], out[1, 2] = b * xy + a * z, 1.0 - b * (xx + zz), b * yz - a * x
    out[2, 0], out[2, 1], out[2, 2] = b * xz - a * y, b * yz + a * x, 1.0 - b * (xx + yy)


@njit(cache=True)
def window_push(times: np.ndarray, rows: np.ndarray, sums: np.ndarray, head_count: np.ndarray, t: float,
                accel_norm: float, rate: np.ndarray, linear_accel: np.ndarray, window_s: float,
                min_samples: int) -> None:
    """One sample into the still detector's window (:class:`imu_velocity.standstill.StillDetector`): a ring
    of stamps and rows [|a|, |a|^2, rate xyz, gravity-free accel xyz] (``head_count``: its oldest slot and
    length; it must have room for one more) and their running ``sums``; then the oldest samples leave
    while the window spans more than ``window_s`` and holds more than ``min_samples``."""
    capacity = times.size
    slot = (head_count[0] + head_count[1]) % capacity
    times[slot] = t
    rows[slot, 0] = accel_norm
    rows[slot, 1] = accel_norm * accel_norm
    for i in range(3):
        rows[slot, 2 + i] = rate[i]
        rows[slot, 5 + i] = linear_accel[i]
    for i in range(8):
        sums[i] += rows[slot, i]
    head_count[1] += 1
    while t - times[head_count[0]] > window_s and head_count[1] > min_samples:
        for i in range(8):
            sums[i] -= rows[head_count[0], i]
        head_count[0] = (head_count[0] + 1) % capacity
        head_count[1] -= 1
