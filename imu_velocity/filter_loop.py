"""The strapdown filter over a whole recording, compiled (numba): one loop, the one entry point to it.

:func:`run_in` takes each sample through :func:`imu_velocity.filter_core.advance` and writes its estimate
as a row, until the end or a sample the Python around it must take (the still-start calibration, a rejected
or unusual sample, a ring that needs room) or finish (a re-initialisation, a moving start learning its
noise floor). Optionally it keeps the pass's shared state at given samples (the smoother's backward pass)
or runs the smoother's stop finder beside the filter, keeping the forward pass's shared state every
:data:`~imu_velocity.stop_finder.SHARED_PERIOD_S` and stopping where a segment ends
(:mod:`imu_velocity.stop_finder`). A live filter runs it one sample at a time. Everything else of the
per-sample path is inlined into it (``inline='always'``): it is compiled once, as one function. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .error_state import shared_covariance, shared_state
from .filter_core import DONE, NEEDS_PYTHON, advance, has_room_for_a_sample, write_row
from .filter_layout import K_SAMPLES, X_INITIALISED, X_LEVER, X_T, arrays_view
from .stop_finder import NO_EVENT, segment_step, share_due, share_into
from .strapdown_kernels import all_finite

__all__ = ['run_in']


@njit(cache=True, nogil=True)
def run_in(floats: np.ndarray, ints: np.ndarray, layout: np.ndarray, cfg: np.ndarray, t: np.ndarray,
           accel: np.ndarray, gyro: np.ndarray, known_still: np.ndarray, start: int, out: np.ndarray,
           clipped: np.ndarray, share_slot: np.ndarray, shared: np.ndarray, shared_cov: np.ndarray,
           share_flags: np.ndarray, share_rows: np.ndarray, share_count: np.ndarray, seg: np.ndarray,
           stop_duration_s: float, max_segment_s: float) -> tuple[int, int]:
    """Samples from ``start`` through the filter on its arena (:func:`imu_velocity.filter_layout.new_arena`),
    each one's estimate into its row of ``out``. Returns (len, ``DONE``) at the end; (index, ``NEEDS_PYTHON``)
    for a sample Python must take; (index, :func:`~imu_velocity.filter_core.advance`'s code) for one Python
    must finish (``clipped`` then holds it as the filter took it); with the stop finder, (index,
    ``CLOSE_AT_STOP`` / ``CLOSE_LONG``) for one that ends a segment (done but for the close).

    Kept shared states (:func:`~imu_velocity.error_state.shared_state` and its covariance): where
    ``share_slot`` of a sample is not -1, into that row of ``shared``, ``shared_cov``; with a stop finder
    (``seg`` not empty: :func:`~imu_velocity.stop_finder.new_segmenter`), when due, appended at
    ``share_count[0]`` with their flags and their sample index in ``share_rows``."""
    a = arrays_view(floats, ints, layout)
    s = a.scalars
    stops = seg.size > 0
    for i in range(start, t.size):
        ti = t[i]
        if (not s[X_INITIALISED] or not math.isfinite(ti) or not all_finite(accel[i], gyro[i]) or ti <= s[X_T]
                or not has_room_for_a_sample(a, cfg) or (stops and share_count[0] >= shared.shape[0])):
            return i, NEEDS_PYTHON
        a.counts[K_SAMPLES] += 1
        code = advance(a, cfg, ti, accel[i], gyro[i], known_still[i], clipped)
        if code != DONE:
            return i, code
        write_row(a, cfg, gyro[i], out[i])
        if share_slot.size and share_slot[i] >= 0:
            q, j = shared_state(a.R, a.v, a.mount, a.ba, a.bg, a.scalars[X_LEVER])
            shared[share_slot[i]] = q
            shared_cov_row = shared_cov[share_slot[i]]
            shared_covariance(j, a.P, shared_cov_row)
        if stops:
            event = segment_step(seg, a, cfg, stop_duration_s, max_segment_s, ti, accel[i], gyro[i], out[i])
            if share_due(seg, out[i]):
                k = share_count[0]
                share_into(a, shared[k], shared_cov[k], share_flags[k])
                share_rows[k] = i
                share_count[0] = k + 1
            if event != NO_EVENT:
                return i, event
    return t.size, DONE
