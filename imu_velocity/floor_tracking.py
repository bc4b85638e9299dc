"""The noise floor tracked at stops: a standstill that shakes the sensor more than the floor allows becomes its
new floor.

A still start measures the floor once. A car parked with its engine off when the logger started, or whose idle
changes later (a cold engine, the air conditioning, a mount working loose), then stands at its stops shaking
more than that floor allows, and the still detector, judging against it, sees no stop at all: no
zero-velocity update, no segment end for the smoother, the speed free to drift. Beside the filter a still
stretch as loose as a still start runs (``FilterArrays.relearn``: spread up to ``still.max_vibration``, block
means agreeing within their own noise) while the filter is slow and not standing; once it has stood the
calibration time, not turning, quieter than the driving before it, and shaking more than the floor allows, it
is a standstill with a floor of its own (:func:`floor_due`), by the margins with which a start that was not still
learns its first floor (:func:`quiet_fraction`, :class:`imu_velocity.noise_adaptation.MovingStartLearner`). A
faulty filter takes one only from a stretch that continues its last standstill (:data:`ADJOINING_S`): its speed is
no evidence of standing, and a floor learnt on a steady cruise takes every cruise for a stop. Compiled (numba) over
the filter's arrays. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .filter_layout import (C_CALIBRATION_S, C_STANDSTILL_S, C_STILL, C_STILL_END, C_STILL_MAX_SPEED, C_TRACK_FLOOR,
                            X_FAULT, X_LAST_STILL, X_QUIET_FROM, X_QUIETEST, X_STILL_UNTIL, FilterArrays, speed_of,
                            turn_tolerance_of)
from .recovery import quietest_driving
from .standstill_kernels import (SPREAD_FACTOR, STRETCH, moments_norm_std, moments_start, spread_threshold,
                                 stretch_add, stretch_reset, stretch_still_span)

__all__ = ['ADJOINING_S', 'CLEARLY_QUIETER', 'LONG_STANDING_SPREAD', 'floor_due', 'quiet_fraction']

CLEARLY_QUIETER = 0.5
"""a faulty filter's speed is no evidence of standing: the stretch it learns from must shake less than this fraction
of the quietest driving (as a standstill that overrules a filter sure it moves, :mod:`imu_velocity.recovery`)"""
LONG_STANDING_SPREAD = SPREAD_FACTOR
"""a stretch of ``health.standstill_s`` may shake up to this many times the quietest driving: on a board whose white
noise drowns the road's shaking, a stop is no quieter than driving, and the quietest tenth of a drive's seconds
reads below the noise itself (the least of many noisy estimates); a steady cruise that stands that long to the
loose test shakes more (wid_trial04: 1.6 times)"""


ADJOINING_S = 1.0
"""a faulty filter's speed is no evidence of standing, but a stretch that began within this time of the filter's
last standstill continues it (the engine started while the car stood, and the filter, its innovations past all
reason against the quiet floor, found itself inconsistent at once), s"""


@njit(cache=True)
def quiet_fraction(span: float, slow: bool, standstill_s: float) -> float:
    """How many times the quietest tenth of the driving before it a still stretch of ``span`` seconds may shake and
    show a floor: as much as it, for a filter slow enough to stand; :data:`CLEARLY_QUIETER` for a faulty one,
    whose speed is no evidence; :data:`LONG_STANDING_SPREAD` for a stretch of ``health.standstill_s``."""
    if span >= standstill_s:
        return LONG_STANDING_SPREAD
    return 1.0 if slow else CLEARLY_QUIETER


@njit(cache=True, inline='always')
def floor_due(a: FilterArrays, cfg: np.ndarray, t: float, accel: np.ndarray, gyro: np.ndarray) -> bool:
    """One sample of a filter that has a floor into its ``relearn`` stretch; whether the stretch now shows a
    standstill the floor does not allow (its own floor is then the new one: Python takes it)."""
    s = a.scalars
    stretch = a.relearn
    # slow, and sure of it: a filter that has lost its speed may take a cruise for a stop
    limit = cfg[C_STILL_MAX_SPEED]
    slow = speed_of(a.v) < limit and a.P[3, 3] + a.P[4, 4] < limit * limit
    start = moments_start(stretch, STRETCH) if stretch[STRETCH] > 0 else t
    adjoining = start - s[X_STILL_UNTIL] <= ADJOINING_S
    if s[X_LAST_STILL] or not cfg[C_TRACK_FLOOR] or not (adjoining if s[X_FAULT] else slow):
        if stretch[STRETCH] > 0:
            stretch_reset(stretch)
        return False
    still = cfg[C_STILL:C_STILL_END]
    stretch_add(stretch, still, False, a.floor, True, False, t, accel, gyro)
    if s[X_FAULT] and stretch[STRETCH] > 0 and moments_start(stretch, STRETCH) - s[X_STILL_UNTIL] > ADJOINING_S:
        stretch_reset(stretch)
        return False
    span = stretch_still_span(stretch, a.bg, turn_tolerance_of(a, still[3]))
    if span < cfg[C_CALIBRATION_S]:
        return False
    spread = moments_norm_std(stretch, STRETCH)
    if spread <= spread_threshold(still[2], True, a.floor, stretch[STRETCH]):
        return False  # the floor allows it: whatever keeps the detector from it, it is not the floor
    start = moments_start(stretch, STRETCH)
    if s[X_QUIET_FROM] != start:
        s[X_QUIET_FROM] = start
        s[X_QUIETEST] = quietest_driving(a, cfg, start)
    quietest = s[X_QUIETEST]
    return math.isnan(quietest) or spread < quiet_fraction(span, not s[X_FAULT], cfg[C_STANDSTILL_S]) * quietest
