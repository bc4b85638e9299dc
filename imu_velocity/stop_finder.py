"""Where the stop-by-stop smoother cuts the drive, and which forward states it keeps: compiled (numba).

:class:`~imu_velocity.smoothing.StopSmoother` ends a segment when the vehicle drives off after a stop of
``smoothing.stop_duration_s`` (a still stretch of the samples alone, as the backward pass's still-start
calibration will see one, that the forward filter agrees is standing, after the vehicle has moved), or
when a drive has gone ``smoothing.max_segment_s`` without one. :func:`segment_step` is that test for one
sample (``SEG_*`` state: the still stretch, whether the vehicle moved, the stop found), and
:func:`share_due` the forward pass's shared state every :data:`SHARED_PERIOD_S`. :func:`run_smoothing`
runs the forward filter (:func:`imu_velocity.filter_core.advance`) with both over a stretch of samples until
a segment ends or a sample needs Python. The live smoother calls the same functions sample by sample.
ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .error_state import shared_covariance, shared_state
from .filter_core import DONE, NEEDS_PYTHON, R_CALIBRATING, R_STILL, R_T, R_VB, advance, has_room_for_a_sample, \
    write_row
from .filter_layout import (C_STILL, C_STILL_END, K_SAMPLES, X_FAULT, X_HAS_FLOOR, X_INITIALISED, X_STARTED_STILL,
                            X_T, FilterArrays, arrays_view, turn_tolerance_of)
from .standstill_kernels import BROKEN, STRETCH, STRETCH_SIZE, stretch_add, stretch_still_span
from .strapdown_kernels import all_finite

__all__ = ['CLOSE_AT_STOP', 'CLOSE_LONG', 'SEG_SIZE', 'SHARED_PERIOD_S', 'new_segmenter', 'run_smoothing_in',
           'segment_step_in', 'share_due']

SHARED_PERIOD_S = 0.02
"""The forward pass keeps its shared state at most this often; the correction is interpolated between."""
MOVING_SPEED = 0.2
"""m/s: a segment ends at a stop only if the vehicle moved faster than this since the last one"""

(SEG_MOVED, SEG_BROKEN_AT_START, SEG_STOP0, SEG_STOP1, SEG_START_T, SEG_SHARE_LAST,
 SEG_SIZE) = range(STRETCH_SIZE, STRETCH_SIZE + 7)
"""the state: the still stretch of the samples (``STRETCH_SIZE`` values), whether the vehicle moved since the
segment began, the stretch's breaks then, the stop that will end the segment (first, last sample time; NaN:
none yet), the segment's first sample time (NaN: none yet), the last shared state's time"""
NO_EVENT, CLOSE_AT_STOP, CLOSE_LONG = 0, 5, 6
""":func:`segment_step`'s verdicts (numbered after :mod:`imu_velocity.filter_core`'s codes)"""
SHARE_SIZE = 2
"""a kept shared state's flags: the pass was faulty, the pass had started still"""


def new_segmenter() -> np.ndarray:
    seg = np.zeros(SEG_SIZE)
    seg[SEG_STOP0] = seg[SEG_STOP1] = seg[SEG_START_T] = np.nan
    seg[SEG_SHARE_LAST] = -np.inf
    return seg


@njit(cache=True)
def start_segment(seg: np.ndarray, first_t: float) -> None:
    """A new segment, its first row at ``first_t`` (NaN: the next sample)."""
    seg[SEG_MOVED] = 0.0
    seg[SEG_BROKEN_AT_START] = seg[BROKEN]
    seg[SEG_STOP0] = seg[SEG_STOP1] = np.nan
    seg[SEG_START_T] = first_t


@njit(cache=True)
def segment_step(seg: np.ndarray, a: FilterArrays, cfg: np.ndarray, stop_duration_s: float, max_segment_s: float,
                 t: float, accel: np.ndarray, gyro: np.ndarray, row: np.ndarray) -> int:
    """One sample (``row``: the forward pass's estimate of it, NaN if rejected): ``CLOSE_AT_STOP`` when it
    drives off a stop (the segment ends with the stop's last sample, ``seg[SEG_STOP1]``), ``CLOSE_LONG`` when
    the segment has gone too long without a stop, else ``NO_EVENT``."""
    still_cfg = cfg[C_STILL:C_STILL_END]
    stretch_add(seg[0:STRETCH_SIZE], still_cfg, a.scalars[X_HAS_FLOOR] != 0.0, a.floor, False, False, t, accel, gyro)
    if math.isnan(seg[SEG_START_T]):
        seg[SEG_START_T] = t
    if math.isnan(row[R_T]) or row[R_CALIBRATING] == 1.0:
        return NO_EVENT
    n, t0, t1 = seg[STRETCH], seg[STRETCH + 1], seg[STRETCH + 2]
    if not math.isnan(seg[SEG_STOP0]) and (n == 0 or t0 != seg[SEG_STOP0]):
        # driving off: the segment ends with the stop's last still sample, so its backward pass calibrates on
        # the whole stop
        return CLOSE_AT_STOP
    # moving: the samples broke the still stretch and the filter saw speed
    speed = math.sqrt(row[R_VB] ** 2 + row[R_VB + 1] ** 2 + row[R_VB + 2] ** 2)
    if not seg[SEG_MOVED] and seg[BROKEN] > seg[SEG_BROKEN_AT_START] and speed > MOVING_SPEED:
        seg[SEG_MOVED] = 1.0
    # the forward pass must agree it stands: on a noisy or averaged sensor a steady cruise looks like standing
    # to the samples, not to a filter that knows its speed
    standing = stretch_still_span(seg[0:STRETCH_SIZE], a.bg, turn_tolerance_of(a, cfg[C_STILL + 3]))
    if seg[SEG_MOVED] and standing >= stop_duration_s and row[R_STILL] == 1.0:
        seg[SEG_STOP0], seg[SEG_STOP1] = t0, t1
    elif math.isnan(seg[SEG_STOP0]) and t - seg[SEG_START_T] > max_segment_s:
        # no stop for too long: what is held so far goes as the forward pass alone (as a drive that ends
        # moving does), and the next segment starts here
        return CLOSE_LONG
    return NO_EVENT


@njit(cache=True)
def share_due(seg: np.ndarray, row: np.ndarray) -> bool:
    """Whether the forward pass keeps its shared state at this sample (and, if so, it is now the last kept)."""
    if math.isnan(row[R_T]) or row[R_CALIBRATING] == 1.0 or row[R_T] - seg[SEG_SHARE_LAST] < SHARED_PERIOD_S * 0.999:
        return False
    seg[SEG_SHARE_LAST] = row[R_T]
    return True


@njit(cache=True)
def share_into(a: FilterArrays, shared: np.ndarray, shared_cov: np.ndarray, flags: np.ndarray) -> None:
    """The pass's shared state, its covariance and its flags (``SHARE_SIZE``) into these rows."""
    q, j = shared_state(a.R, a.v, a.mount, a.ba, a.bg)
    shared[:] = q
    shared_covariance(j, a.P, shared_cov)
    flags[0] = 1.0 if a.scalars[X_FAULT] else 0.0
    flags[1] = a.scalars[X_STARTED_STILL]


@njit(cache=True)
def segment_step_in(floats: np.ndarray, ints: np.ndarray, layout: np.ndarray, seg: np.ndarray, cfg: np.ndarray,
                    stop_duration_s: float, max_segment_s: float, t: float, accel: np.ndarray, gyro: np.ndarray,
                    row: np.ndarray, shared: np.ndarray, shared_cov: np.ndarray, flags: np.ndarray) -> tuple[int, bool]:
    """:func:`segment_step` and :func:`share_due` (with :func:`share_into` these rows when due) for a sample
    the filter's Python path took: returns the segment's verdict and whether a state was kept."""
    a = arrays_view(floats, ints, layout)
    event = segment_step(seg, a, cfg, stop_duration_s, max_segment_s, t, accel, gyro, row)
    due = share_due(seg, row)
    if due:
        share_into(a, shared, shared_cov, flags)
    return event, due


@njit(cache=True)
def run_smoothing_in(floats: np.ndarray, ints: np.ndarray, layout: np.ndarray, seg: np.ndarray, cfg: np.ndarray,
                     stop_duration_s: float, max_segment_s: float, t: np.ndarray, accel: np.ndarray,
                     gyro: np.ndarray, start: int, out: np.ndarray, clipped: np.ndarray, shared: np.ndarray,
                     shared_cov: np.ndarray, share_flags: np.ndarray, share_rows: np.ndarray,
                     share_count: np.ndarray) -> tuple[int, int]:
    """The smoother's forward pass from ``start``: each sample through the filter (its estimate into ``out``),
    :func:`segment_step` and :func:`share_due` (kept states appended at ``share_count[0]``, with their sample
    index in ``share_rows``), until the end (len, ``DONE``), a sample Python must take (its index,
    ``NEEDS_PYTHON``) or finish (its index, :func:`~imu_velocity.filter_core.advance`'s code), or one that
    ends a segment (its index, ``CLOSE_AT_STOP`` / ``CLOSE_LONG``; done but for the close)."""
    a = arrays_view(floats, ints, layout)
    s = a.scalars
    for i in range(start, t.size):
        ti = t[i]
        if (not s[X_INITIALISED] or not math.isfinite(ti) or not all_finite(accel[i], gyro[i]) or ti <= s[X_T]
                or not has_room_for_a_sample(a, cfg) or share_count[0] >= shared.shape[0]):
            return i, NEEDS_PYTHON
        a.counts[K_SAMPLES] += 1
        code = advance(a, cfg, ti, accel[i], gyro[i], False, clipped)
        if code != DONE:
            return i, code
        write_row(a, cfg, gyro[i], out[i])
        event = segment_step(seg, a, cfg, stop_duration_s, max_segment_s, ti, accel[i], gyro[i], out[i])
        if share_due(seg, out[i]):
            k = share_count[0]
            share_into(a, shared[k], shared_cov[k], share_flags[k])
            share_rows[k] = i
            share_count[0] = k + 1
        if event != NO_EVENT:
            return i, event
    return t.size, DONE
