"""Undoing the zero-velocity updates a windowed still detector makes after the vehicle has moved off.

The detector looks back a whole window, so it leaves 'still' late: the vehicle was already moving
during the last window's zero-velocity updates. The filter keeps that window of samples, each with its
state before it (a ring in :class:`~imu_velocity.filter_layout.FilterArrays`: :func:`remember`), so it
can go back to the state before the window (:func:`restore`) and run its samples again without those
updates (:func:`imu_velocity.filter_core.undo_late_zupts`). Compiled (numba). ROS-free.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .filter_layout import N_ERR, X_LAST_NHC, X_LEVER, X_NHC_COUNT, FilterArrays

__all__ = ['clear', 'has_room', 'remember', 'restore']


@njit(cache=True, inline='always')
def clear(a: FilterArrays) -> None:
    """Forget the window: the samples before now belong to a state no rollback may return to."""
    a.rollback_head_count[0] = a.rollback_head_count[1] = 0


@njit(cache=True, inline='always')
def has_room(a: FilterArrays) -> bool:
    return a.rollback_head_count[1] < a.rollback_times.size


@njit(cache=True, inline='always')
def _snapshot(a: FilterArrays, out: np.ndarray) -> None:
    """What a rollback goes back to: the state the updates change."""
    k = 0
    for i in range(3):
        out[k + i] = a.p[i]
        out[k + 3 + i] = a.v[i]
        out[k + 6 + i] = a.ba[i]
        out[k + 9 + i] = a.bg[i]
        for j in range(3):
            out[k + 12 + 3 * i + j] = a.R[i, j]
            out[k + 21 + 3 * i + j] = a.mount[i, j]
    k = 30
    for i in range(N_ERR):
        for j in range(N_ERR):
            out[k + N_ERR * i + j] = a.P[i, j]
    k += N_ERR * N_ERR
    out[k] = a.scalars[X_LAST_NHC]
    out[k + 1] = a.scalars[X_LEVER]


@njit(cache=True, inline='always')
def restore(a: FilterArrays, snap: np.ndarray) -> None:
    a.nhc_sum[:] = 0.0
    a.scalars[X_NHC_COUNT] = 0.0
    for i in range(3):
        a.p[i] = snap[i]
        a.v[i] = snap[3 + i]
        a.ba[i] = snap[6 + i]
        a.bg[i] = snap[9 + i]
        for j in range(3):
            a.R[i, j] = snap[12 + 3 * i + j]
            a.mount[i, j] = snap[21 + 3 * i + j]
    k = 30
    for i in range(N_ERR):
        for j in range(N_ERR):
            a.P[i, j] = snap[k + N_ERR * i + j]
    k += N_ERR * N_ERR
    a.scalars[X_LAST_NHC] = snap[k]
    a.scalars[X_LEVER] = snap[k + 1]


@njit(cache=True, inline='always')
def remember(a: FilterArrays, t: float, accel: np.ndarray, gyro: np.ndarray, doubt: np.ndarray,
             keep_s: float) -> None:
    """One sample about to be processed, with the filter's state before it; the ring keeps ``keep_s``
    (it must have room for one more: :func:`has_room`)."""
    hc = a.rollback_head_count
    capacity = a.rollback_times.size
    slot = (hc[0] + hc[1]) % capacity
    a.rollback_times[slot] = t
    sample = a.rollback_samples[slot]
    for i in range(3):
        sample[i] = accel[i]
        sample[3 + i] = gyro[i]
    for i in range(6):
        sample[6 + i] = doubt[i]
    _snapshot(a, a.rollback_states[slot])
    hc[1] += 1
    while hc[1] > 0 and t - a.rollback_times[hc[0]] > keep_s:
        hc[0] = (hc[0] + 1) % capacity
        hc[1] -= 1


def grown(a: FilterArrays) -> FilterArrays:
    """The arrays with twice the rollback ring, its entries in order from slot 0."""
    head, count = int(a.rollback_head_count[0]), int(a.rollback_head_count[1])
    size = a.rollback_times.size
    order = (head + np.arange(count)) % size
    times = np.empty(2 * size)
    samples = np.empty((2 * size, a.rollback_samples.shape[1]))
    states = np.empty((2 * size, a.rollback_states.shape[1]))
    times[:count], samples[:count], states[:count] = a.rollback_times[order], a.rollback_samples[order], \
        a.rollback_states[order]
    a.rollback_head_count[0] = 0
    return a._replace(rollback_times=times, rollback_samples=samples, rollback_states=states)
