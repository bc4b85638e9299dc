"""Where the stop-by-stop smoother cuts the drive, and which forward states it keeps: compiled (numba).

:class:`~imu_velocity.smoothing.StopSmoother` ends a segment when the vehicle drives off after a stop of
``smoothing.stop_duration_s`` (a still stretch of the samples alone, as the backward pass's still-start
calibration will see one, after the vehicle has moved, of which the forward filter has said standing for the
calibration time: the stop begins there), or
when a drive has gone ``smoothing.max_segment_s`` without one. :func:`segment_step` is that test for one
sample (``SEG_*`` state: the still stretch, whether the vehicle moved, the stop found), and
:func:`share_due` the forward pass's shared state every :data:`SHARED_PERIOD_S`; the batch loop
(:mod:`imu_velocity.filter_loop`) runs them beside the forward filter, and the live smoother calls them
sample by sample.
ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .error_state import shared_covariance, shared_state
from .filter_core import R_CALIBRATING, R_STILL, R_T, R_VB
from .filter_layout import (C_CALIBRATION_S, C_STILL, C_STILL_END, X_FAULT, X_HAS_FLOOR, X_LEVER, X_STARTED_STILL,
                            FilterArrays, arrays_view, turn_tolerance_of)
from .standstill_kernels import BROKEN, STRETCH, STRETCH_SIZE, stretch_add, stretch_still_span

__all__ = ['CLOSE_AT_STOP', 'CLOSE_LONG', 'NO_EVENT', 'SEG_SIZE', 'SHARED_PERIOD_S', 'new_segmenter', 'segment_step',
           'segment_step_in', 'share_due', 'share_into']

SHARED_PERIOD_S = 0.02
"""The forward pass keeps its shared state at most this often; the correction is interpolated between."""
MOVING_SPEED = 0.2
"""m/s: a segment ends at a stop only if the vehicle moved faster than this since the last one"""

(SEG_MOVED, SEG_BROKEN_AT_START, SEG_STOP0, SEG_STOP1, SEG_START_T, SEG_SHARE_LAST, SEG_STOP_STRETCH,
 SEG_STILL_SINCE, SEG_SIZE) = range(STRETCH_SIZE, STRETCH_SIZE + 9)
"""the state: the still stretch of the samples (``STRETCH_SIZE`` values), whether the vehicle moved since the
segment began, the stretch's breaks then, the stop that will end the segment (first, last sample time; NaN:
none yet), the segment's first sample time (NaN: none yet), the last shared state's time, the first sample time
of the still stretch the stop lies in, since when the forward pass has said standing (NaN: it does not)"""
NO_EVENT, CLOSE_AT_STOP, CLOSE_LONG = 0, 5, 6
""":func:`segment_step`'s verdicts (numbered after :mod:`imu_velocity.filter_core`'s codes)"""
SHARE_SIZE = 2
"""a kept shared state's flags: the pass was faulty, the pass had started still"""


def new_segmenter() -> np.ndarray:
    seg = np.zeros(SEG_SIZE)
    seg[SEG_STOP0] = seg[SEG_STOP1] = seg[SEG_START_T] = seg[SEG_STOP_STRETCH] = seg[SEG_STILL_SINCE] = np.nan
    seg[SEG_SHARE_LAST] = -np.inf
    return seg


@njit(cache=True, inline='always')
def start_segment(seg: np.ndarray, first_t: float) -> None:
    """A new segment, its first row at ``first_t`` (NaN: the next sample)."""
    seg[SEG_MOVED] = 0.0
    seg[SEG_BROKEN_AT_START] = seg[BROKEN]
    seg[SEG_STOP0] = seg[SEG_STOP1] = seg[SEG_STOP_STRETCH] = np.nan
    seg[SEG_START_T] = first_t


@njit(cache=True, inline='always')
def segment_step(seg: np.ndarray, a: FilterArrays, cfg: np.ndarray, stop_duration_s: float, max_segment_s: float,
                 t: float, accel: np.ndarray, gyro: np.ndarray, row: np.ndarray) -> int:
    """One sample (``row``: the forward pass's estimate of it, NaN if rejected): ``CLOSE_AT_STOP`` when it
    drives off a stop, or stands at one with the segment past ``max_segment_s`` (the segment ends with the stop's
    last sample so far, ``seg[SEG_STOP1]``), ``CLOSE_LONG`` when the segment has gone too long without a stop,
    else ``NO_EVENT``."""
    still_cfg = cfg[C_STILL:C_STILL_END]
    stretch_add(seg[0:STRETCH_SIZE], still_cfg, a.scalars[X_HAS_FLOOR] != 0.0, a.floor, False, False, t, accel, gyro)
    if math.isnan(seg[SEG_START_T]):
        seg[SEG_START_T] = t
    if math.isnan(row[R_T]) or row[R_CALIBRATING] == 1.0:
        return NO_EVENT
    n, t0, t1 = seg[STRETCH], seg[STRETCH + 1], seg[STRETCH + 2]
    if row[R_STILL] != 1.0:
        seg[SEG_STILL_SINCE] = np.nan
    elif math.isnan(seg[SEG_STILL_SINCE]):
        seg[SEG_STILL_SINCE] = t
    if not math.isnan(seg[SEG_STOP0]) and (n == 0 or t0 != seg[SEG_STOP_STRETCH]):
        # driving off: the segment ends with the stop's last still sample, so its backward pass calibrates on
        # the whole stop
        return CLOSE_AT_STOP
    # moving: the samples broke the still stretch and the filter saw speed
    speed = math.sqrt(row[R_VB] ** 2 + row[R_VB + 1] ** 2 + row[R_VB + 2] ** 2)
    if not seg[SEG_MOVED] and seg[BROKEN] > seg[SEG_BROKEN_AT_START] and speed > MOVING_SPEED:
        seg[SEG_MOVED] = 1.0
    # the forward pass must agree it stands, and the stop begins where it does: on a noisy or averaged sensor
    # a steady cruise, or steady braking before the halt, looks like standing to the samples, not to a filter
    # that knows its speed and its tilt
    standing = stretch_still_span(seg[0:STRETCH_SIZE], a.bg, turn_tolerance_of(a, cfg[C_STILL + 3]))
    first = max(t0, seg[SEG_STILL_SINCE]) if row[R_STILL] == 1.0 else t1
    if seg[SEG_MOVED] and standing >= stop_duration_s and t1 - first >= min(stop_duration_s, cfg[C_CALIBRATION_S]):
        seg[SEG_STOP0], seg[SEG_STOP1], seg[SEG_STOP_STRETCH] = first, t1, t0
        if t - seg[SEG_START_T] > max_segment_s:
            # parked for long: the segment ends with the stop so far (held rows stay bounded however long the
            # vehicle stands), and the next one starts standing
            return CLOSE_AT_STOP
    elif math.isnan(seg[SEG_STOP0]) and t - seg[SEG_START_T] > max_segment_s:
        # no stop for too long: what is held so far goes as the forward pass alone (as a drive that ends
        # moving does), and the next segment starts here
        return CLOSE_LONG
    return NO_EVENT


@njit(cache=True, inline='always')
def share_due(seg: np.ndarray, row: np.ndarray) -> bool:
    """Whether the forward pass keeps its shared state at this sample (and, if so, it is now the last kept)."""
    if math.isnan(row[R_T]) or row[R_CALIBRATING] == 1.0 or row[R_T] - seg[SEG_SHARE_LAST] < SHARED_PERIOD_S * 0.999:
        return False
    seg[SEG_SHARE_LAST] = row[R_T]
    return True


@njit(cache=True, inline='always')
def share_into(a: FilterArrays, shared: np.ndarray, shared_cov: np.ndarray, flags: np.ndarray) -> None:
    """The pass's shared state, its covariance and its flags (``SHARE_SIZE``) into these rows."""
    q, j = shared_state(a.R, a.v, a.mount, a.ba, a.bg, a.scalars[X_LEVER])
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
