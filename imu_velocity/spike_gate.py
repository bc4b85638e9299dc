"""Spike clipping of accelerometer samples (the thesis's potholes), ahead of the strapdown filter.

The test is a per-axis distance of the sample from a fast running mean, in units of a slowly learnt
spread plus a floor (m/s²), so a pothole's kick is cut while vibration and braking, which build up,
pass. Compiled (numba) over the filter's arrays (:class:`~imu_velocity.filter_layout.FilterArrays`:
the running mean and variance, and in the scalars whether the gate has a mean yet and how long it has run).
ROS-free.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .filter_layout import (C_SPIKE_FLOOR, C_SPIKE_MEAN_TAU, C_SPIKE_SIGMA, C_SPIKE_VAR_TAU, C_SPIKE_WARMUP,
                            X_SPIKE_ELAPSED, X_SPIKE_READY, FilterArrays)
from .strapdown_kernels import clip_spike

__all__ = ['spike_gate_apply', 'spike_gate_reset']


@njit(cache=True, inline='always')
def spike_gate_reset(a: FilterArrays) -> None:
    a.scalars[X_SPIKE_READY] = 0.0
    a.scalars[X_SPIKE_ELAPSED] = 0.0
    a.spike_var[:] = 0.0


@njit(cache=True, inline='always')
def spike_gate_apply(s: np.ndarray, spike_mean: np.ndarray, spike_var: np.ndarray, cfg: np.ndarray,
                     accel: np.ndarray, dt: float, out: np.ndarray, removed: np.ndarray) -> bool:
    """``out`` = the sample, clipped; ``removed`` = what was cut off it per axis. Returns whether anything was
    (``s``: the filter's scalars)."""
    if not s[X_SPIKE_READY]:
        s[X_SPIKE_READY] = 1.0
        spike_mean[:] = accel
        out[:] = accel
        return False
    k = cfg[C_SPIKE_SIGMA]
    armed = k > 0 and s[X_SPIKE_ELAPSED] >= cfg[C_SPIKE_WARMUP]
    cut = clip_spike(accel, spike_mean, spike_var, k, cfg[C_SPIKE_FLOOR], armed,
                     min(dt / cfg[C_SPIKE_MEAN_TAU], 1.0), min(dt / cfg[C_SPIKE_VAR_TAU], 1.0), out, removed)
    s[X_SPIKE_ELAPSED] += dt
    return cut
