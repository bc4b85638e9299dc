"""What the strapdown filter does about its health.

:func:`watch` acts on :mod:`~imu_velocity.health`'s judgement: on a fault it widens the velocity
covariance (the odometry says it does not know), keeps the speed within the vehicle's limit, and asks for
a re-initialisation at the next standstill the samples show. It also makes the one judgement the filter's
own updates cannot: a filter sure it still moves gets no zero-velocity update at a stop, so a standstill
the samples alone show beyond doubt for ``health.standstill_s`` is a fault of its own. Only a standstill
that settles it re-initialises a faulty filter (:func:`settles_it`; ``health.cautious_reinit`` live,
``smoothing.cautious_reinit`` in the smoother's passes).

Two still stretches of the samples alone run beside the filter (``standing``, and ``beyond_doubt``:
shaking no more than the noise floor itself), with the spread of |a| of each second the filter took for
driving. Compiled (numba) over the filter's arrays (:class:`~imu_velocity.filter_layout.FilterArrays`);
:class:`FaultRecovery` is their Python view. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .calibration import StillStretch
from .config import EstimatorConfig
from .filter_layout import (C_CALIBRATION_S, C_CLEAR_STANDSTILL_S, C_HEALTH_CAUTIOUS, C_MAX_BIAS_SHIFT_DPS,
                            C_MAX_MEAN_NIS, C_MAX_MOUNT_SHIFT_DEG, C_MAX_REVERSE, C_MAX_SPEED, C_MIN_DRIVING_S,
                            C_NIS_WINDOW, C_REVERSE_LIMIT, C_SMOOTHING_CAUTIOUS, C_STANDSTILL_S, C_STILL, C_STILL_END,
                            C_STILL_MAX_SPEED, DRIVING_BLOCKS, K_FAULTS, X_FAULT, X_HAS_FLOOR, X_MOUNT_SLACK_DEG,
                            X_SMOOTHER_PASS, X_STARTED_STILL, X_STILL_UNTIL, FilterArrays, backing_speed_of,
                            hold_backing_speed, speed_of, turn_tolerance_of)
from .health import health_check
from .standstill_kernels import STRETCH, moments_add, moments_end, moments_norm_std, moments_reset, moments_span, \
    moments_start, stretch_add, stretch_still_span
from .strapdown_kernels import covariance_ok

__all__ = ['NO_ACTION', 'REINIT_BEYOND_DOUBT', 'REINIT_STANDING', 'FaultRecovery', 'quietest_driving', 'watch']

DRIVING_BLOCK_S = 1.0
APPROACH_S = 3.0
"""the seconds of driving before a standstill began that are its approach (braking, the body settling on its
springs, the still stretch restarting while it does): what a standstill is weighed against is the driving
before them"""
NO_ACTION, REINIT_BEYOND_DOUBT, REINIT_STANDING = range(3)
"""what :func:`watch` asks of the filter: nothing, or a re-initialisation from one of the two stretches"""


@njit(cache=True, inline='always')
def _rotation_angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Angle of the rotation a b^T, rad."""
    trace = 0.0
    for i in range(3):
        for k in range(3):
            trace += a[i, k] * b[i, k]
    return math.acos(min(1.0, max(-1.0, (trace - 1.0) / 2.0)))


@njit(cache=True, inline='always')
def _driving(a: FilterArrays, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
    """One sample of what the filter takes for driving: the spread of |a| per second of it."""
    block = a.driving_block
    moments_add(block, 0, t, accel, gyro)
    if moments_span(block, 0) >= DRIVING_BLOCK_S:
        hc = a.driving_head_count
        slot = (hc[0] + hc[1]) % DRIVING_BLOCKS
        a.driving_spread[slot, 0] = moments_norm_std(block, 0)
        a.driving_spread[slot, 1] = moments_end(block, 0)
        if hc[1] < DRIVING_BLOCKS:
            hc[1] += 1
        else:
            hc[0] = (hc[0] + 1) % DRIVING_BLOCKS
        moments_reset(block, 0)


@njit(cache=True)
def tenth_percentile(values: np.ndarray) -> float:
    """``np.percentile(values, 10)`` (linear interpolation, numpy's rounding of it): numba's own costs the
    filter's compile twenty seconds."""
    ordered = np.sort(values)
    rank = 0.1 * (ordered.size - 1)
    low = int(math.floor(rank))
    high = min(low + 1, ordered.size - 1)
    frac = rank - low
    below, above = ordered[low], ordered[high]
    return above - (above - below) * (1.0 - frac) if frac >= 0.5 else below + (above - below) * frac


@njit(cache=True, inline='always')
def quietest_driving(a: FilterArrays, cfg: np.ndarray, start: float) -> float:
    """The quietest tenth of the spread of |a| of the seconds the filter took for driving before a still stretch
    from ``start``, its approach left out (:data:`APPROACH_S`); NaN with less than ``health.min_driving_s`` of
    them."""
    count = a.driving_head_count[1]
    before = start - APPROACH_S
    spreads = np.empty(count)
    n = 0
    for k in range(count):
        if a.driving_spread[k, 1] <= before:
            spreads[n] = a.driving_spread[k, 0]
            n += 1
    if n < max(cfg[C_MIN_DRIVING_S] / DRIVING_BLOCK_S, 1.0):
        return np.nan
    return tenth_percentile(spreads[:n])


@njit(cache=True, inline='always')
def clearly_quieter(a: FilterArrays, cfg: np.ndarray) -> bool:
    """Whether a standstill beyond doubt shakes less than half what the quietest tenth of the driving before
    it did (:func:`quietest_driving`)."""
    quietest = quietest_driving(a, cfg, moments_start(a.beyond_doubt, STRETCH))
    return not math.isnan(quietest) and moments_norm_std(a.beyond_doubt, STRETCH) < 0.5 * quietest


@njit(cache=True, inline='always')
def standing_for(a: FilterArrays, cfg: np.ndarray) -> float:
    """How long the samples alone have stood still, not turning (within the gyro bias's doubt), s."""
    return stretch_still_span(a.standing, a.bg, turn_tolerance_of(a, cfg[C_STILL + 3]))


@njit(cache=True, inline='always')
def _clear_standstill(a: FilterArrays, cfg: np.ndarray, beyond_doubt: float) -> bool:
    return beyond_doubt >= cfg[C_CALIBRATION_S] and clearly_quieter(a, cfg)


@njit(cache=True, inline='always')
def settles_it(a: FilterArrays, cfg: np.ndarray, beyond_doubt: float) -> bool:
    """Whether the standstill so far is one a cautious filter re-initialises at: beyond doubt for the
    calibration time and clearly quieter than the driving, or standing for ``health.standstill_s`` (a noisy
    sensor shows a steady cruise as standing for seconds)."""
    if max(beyond_doubt, standing_for(a, cfg)) >= cfg[C_STANDSTILL_S]:
        return True
    return _clear_standstill(a, cfg, beyond_doubt)


@njit(cache=True, inline='always')
def _reinitialise(a: FilterArrays, cfg: np.ndarray, beyond_doubt: float) -> int:
    """Which stretch to start again from, once one spans a still start."""
    if beyond_doubt >= cfg[C_CALIBRATION_S]:
        return REINIT_BEYOND_DOUBT
    if standing_for(a, cfg) >= cfg[C_CALIBRATION_S]:
        return REINIT_STANDING
    return NO_ACTION


@njit(cache=True, inline='always')
def watch(a: FilterArrays, cfg: np.ndarray, t: float, accel: np.ndarray, gyro: np.ndarray) -> int:
    """Judge the state; on a fault, say so in the covariance and keep the speed physical; returns the
    re-initialisation it asks for (``REINIT_*``), or ``NO_ACTION``."""
    s = a.scalars
    still = cfg[C_STILL:C_STILL_END]
    has_floor = s[X_HAS_FLOOR] != 0.0
    stretch_add(a.standing, still, has_floor, a.floor, False, False, t, accel, gyro)
    stretch_add(a.beyond_doubt, still, has_floor, a.floor, False, True, t, accel, gyro)
    speed = speed_of(a.v)
    shift = _rotation_angle_between(a.mount, a.mount_start)
    was = s[X_FAULT]
    # without a still start there is no bias to have wandered from
    bias_shift = 0.0
    if s[X_STARTED_STILL]:
        acc = 0.0
        for i in range(3):
            d = a.bg[i] - a.bg_start[i]
            acc += d * d
        bias_shift = math.sqrt(acc)
    # no turning test here: a filter that is this far off may have its gyro bias wrong too, and no vehicle
    # turns steadily for that long shaking no more than it does standing
    beyond_doubt = moments_span(a.beyond_doubt, STRETCH)
    stopped = 0.0
    if speed > cfg[C_STILL_MAX_SPEED]:
        if beyond_doubt < DRIVING_BLOCK_S:  # the samples do not show a standstill either
            _driving(a, t, accel, gyro)
        # the stretch judges the samples a block at a time: it shows a standstill the filter denies only once a
        # block the filter took for driving has closed in it (a pull-away the filter saw is not yet in it)
        if (beyond_doubt >= min(cfg[C_CLEAR_STANDSTILL_S], cfg[C_STANDSTILL_S])
                and moments_end(a.beyond_doubt, STRETCH) > s[X_STILL_UNTIL]):
            # the samples overrule the filter sooner where driving has shaken the sensor far harder than
            # standing does
            needed = cfg[C_CLEAR_STANDSTILL_S] if clearly_quieter(a, cfg) else cfg[C_STANDSTILL_S]
            stopped = beyond_doubt if beyond_doubt >= needed else 0.0
    smoother_pass = s[X_SMOOTHER_PASS] != 0.0
    backing = backing_speed_of(a) if cfg[C_REVERSE_LIMIT] or not smoother_pass else 0.0
    health_check(s, a.nis_head_count, cfg[C_MAX_SPEED], cfg[C_MAX_REVERSE],
                 cfg[C_MAX_MOUNT_SHIFT_DEG] + s[X_MOUNT_SLACK_DEG],
                 cfg[C_MAX_BIAS_SHIFT_DPS], int(cfg[C_NIS_WINDOW]), cfg[C_MAX_MEAN_NIS], speed, shift, bias_shift,
                 covariance_ok(a.P), stopped, backing)
    if s[X_FAULT] == 0.0:
        # a filter that started moving has had no still start: the first standstill beyond doubt and clearly
        # quieter than the driving is one (a noisy sensor shows a steady cruise as standing)
        if not s[X_STARTED_STILL] and _clear_standstill(a, cfg, beyond_doubt):
            return _reinitialise(a, cfg, beyond_doubt)
        return NO_ACTION
    if was == 0.0:
        a.counts[K_FAULTS] += 1
        # whatever the filter believed about its speed, it does not know it
        floor = max(speed, 1.0) ** 2
        for i in range(3):
            for j in range(3):
                a.P[3 + i, 3 + j] = max(a.P[3 + i, 3 + i], floor) if i == j else 0.0
    limit = cfg[C_MAX_SPEED]
    if speed > limit:
        for i in range(3):
            a.v[i] = a.v[i] * (limit / speed)
    if backing > cfg[C_MAX_REVERSE]:
        hold_backing_speed(a, cfg[C_MAX_REVERSE])
    if not covariance_ok(a.P):
        n = a.P.shape[0]
        for i in range(n):
            d = a.P[i, i]
            for j in range(n):
                a.P[i, j] = 0.0
            a.P[i, i] = abs(d) if math.isfinite(d) else 1e6
    cautious = cfg[C_SMOOTHING_CAUTIOUS] if smoother_pass else cfg[C_HEALTH_CAUTIOUS]
    if cautious and not settles_it(a, cfg, beyond_doubt):
        return NO_ACTION
    return _reinitialise(a, cfg, beyond_doubt)


class FaultRecovery:
    """The Python view of one filter's recovery state: the two still stretches of the samples alone."""

    def __init__(self, config: EstimatorConfig, arrays: FilterArrays) -> None:
        self.config = config
        self.arrays = arrays
        self.standing = StillStretch(config.still, state=arrays.standing)
        """the current still stretch of the samples alone, whatever the filter believes"""
        self.beyond_doubt = StillStretch(config.still, strict=True, state=arrays.beyond_doubt)
        """the same, shaking no more than the noise floor itself: evidence strong enough to overrule a filter
        that believes it moves"""

    def restart(self) -> None:
        """The filter (re-)initialised: what it starts from is what later states are judged against."""
        a = self.arrays
        a.mount_start[:] = a.mount
        a.bg_start[:] = a.bg
