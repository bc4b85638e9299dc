"""Compiled standstill tests (numba): running moments, the noise floor's thresholds, the still stretch and
the still detector's verdict, over flat arrays.

The classes of :mod:`imu_velocity.calibration` and :mod:`imu_velocity.standstill` keep their state in
these arrays and call these functions; so does the filter's compiled per-sample path
(:mod:`imu_velocity.filter_core`). Layouts:

- running moments (:data:`MOMENTS_SIZE` values from an offset): ``[n, t0, t1, sums (7), squares (7)]`` of
  the rows [accel xyz, gyro xyz, |accel|];
- a noise floor (:data:`FLOOR_SIZE`): ``[accel_std (3), gyro_std (3), accel_norm_std, accel_block_std (3),
  gyro_block_std (3), block_s, samples, accel_block_norm, gyro_block_norm]``;
- still settings (:data:`STILL_SIZE`): ``[window_s, max_window_s, accel_std, gyro_rate, linear_accel,
  max_vibration]``;
- a still stretch (:data:`STRETCH_SIZE`): the stretch's moments, its blocks' means' moments, the open
  block's moments, then ``[broken, moved_off]``.

Each function uncompiled (``.py_func``, or ``NUMBA_DISABLE_JIT=1``) is its own reference. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernels import accumulate_moments

__all__ = ['FLOOR_SIZE', 'MOMENTS_SIZE', 'STILL_SIZE', 'STRETCH_SIZE', 'detector_excess', 'detector_full',
           'detector_is_still', 'detector_window_s', 'floor_mean_error', 'floor_window_s', 'mean_threshold',
           'moments_add', 'moments_mean', 'moments_merge', 'moments_norm_std', 'moments_reset', 'moments_span',
           'moments_var', 'spread_factor', 'spread_threshold', 'stretch_add', 'stretch_flush', 'stretch_reset',
           'stretch_still_span',
           'strict_spread_threshold']

MEAN_SIGMAS = 3.0
SPREAD_FACTOR = 1.25
SPREAD_SIGMAS = 3.0
QUIET_FRACTION = 0.5
MIN_WINDOW_SAMPLES = 6

MOMENTS_SIZE = 17
_N, _T0, _T1, _SUM, _SQ = 0, 1, 2, 3, 10
FLOOR_SIZE = 17
F_ACCEL_NORM_STD, F_BLOCK_S, F_SAMPLES, F_ACCEL_BLOCK_NORM, F_GYRO_BLOCK_NORM = 6, 13, 14, 15, 16
STILL_SIZE = 6
S_WINDOW, S_MAX_WINDOW, S_ACCEL_STD, S_GYRO_RATE, S_LINEAR_ACCEL, S_MAX_VIBRATION = range(6)
STRETCH, BLOCK_MEANS, BLOCK = 0, MOMENTS_SIZE, 2 * MOMENTS_SIZE
BROKEN, MOVED_OFF = 3 * MOMENTS_SIZE, 3 * MOMENTS_SIZE + 1
STRETCH_SIZE = 3 * MOMENTS_SIZE + 2


# ------------------------------------------------------------ running moments

@njit(cache=True)
def moments_reset(m: np.ndarray, o: int) -> None:
    for i in range(MOMENTS_SIZE):
        m[o + i] = 0.0


@njit(cache=True)
def moments_add(m: np.ndarray, o: int, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
    if m[o + _N] == 0:
        m[o + _T0] = t
    m[o + _T1] = t
    m[o + _N] += 1
    accumulate_moments(m[o + _SUM:o + _SQ], m[o + _SQ:o + MOMENTS_SIZE], accel, gyro)


@njit(cache=True)
def moments_merge(m: np.ndarray, o: int, other: np.ndarray, oo: int) -> None:
    if other[oo + _N] == 0:
        return
    if m[o + _N] == 0:
        m[o + _T0] = other[oo + _T0]
    m[o + _T1] = other[oo + _T1]
    m[o + _N] += other[oo + _N]
    for i in range(14):
        m[o + _SUM + i] += other[oo + _SUM + i]


@njit(cache=True)
def moments_span(m: np.ndarray, o: int) -> float:
    return m[o + _T1] - m[o + _T0] if m[o + _N] else 0.0


@njit(cache=True)
def moments_start(m: np.ndarray, o: int) -> float:
    """The first sample's stamp (0 with none)."""
    return m[o + _T0] if m[o + _N] else 0.0


@njit(cache=True)
def moments_end(m: np.ndarray, o: int) -> float:
    """The last sample's stamp (0 with none)."""
    return m[o + _T1] if m[o + _N] else 0.0


@njit(cache=True)
def moments_mean(m: np.ndarray, o: int, i: int) -> float:
    return m[o + _SUM + i] / max(m[o + _N], 1.0)


@njit(cache=True)
def moments_var(m: np.ndarray, o: int, i: int) -> float:
    mean = moments_mean(m, o, i)
    return max(m[o + _SQ + i] / max(m[o + _N], 1.0) - mean * mean, 0.0)


@njit(cache=True)
def moments_norm_std(m: np.ndarray, o: int) -> float:
    """Std of |accel|, m/s²."""
    return math.sqrt(moments_var(m, o, 6))


# ------------------------------------------------------------ the noise floor's thresholds

@njit(cache=True)
def _needed(floor: np.ndarray, block_norm: float, threshold: float) -> float:
    if threshold <= 0:
        return math.inf
    return floor[F_BLOCK_S] * (MEAN_SIGMAS * block_norm / threshold) ** 2


@njit(cache=True)
def floor_window_s(floor: np.ndarray, still: np.ndarray) -> float:
    """The window the mean tests need on this floor's noise, within ``max_window_s``
    (:meth:`imu_velocity.standstill.NoiseFloor.window_s`)."""
    needed = max(_needed(floor, floor[F_ACCEL_BLOCK_NORM], still[S_LINEAR_ACCEL]),
                 _needed(floor, floor[F_GYRO_BLOCK_NORM], still[S_GYRO_RATE]))
    return min(max(still[S_WINDOW], needed), max(still[S_MAX_WINDOW], still[S_WINDOW]))


@njit(cache=True)
def floor_mean_error(floor: np.ndarray, block_norm: float, window_s: float) -> float:
    return block_norm * math.sqrt(floor[F_BLOCK_S] / max(window_s, 1e-9))


@njit(cache=True)
def mean_threshold(absolute: float, error: float) -> float:
    return max(absolute, MEAN_SIGMAS * error)


@njit(cache=True)
def _sampling_bound(floor: np.ndarray, samples: float) -> float:
    """The spread ratio :data:`SPREAD_SIGMAS` standard errors of the ratio of the two variances allow (white
    noise: 2/n each); :data:`SPREAD_FACTOR` where a count is unknown or too small."""
    if samples < 2 or floor[F_SAMPLES] < 2:
        return SPREAD_FACTOR
    error = math.sqrt(2.0 / (samples - 1) + 2.0 / (floor[F_SAMPLES] - 1))
    return math.sqrt(1.0 + SPREAD_SIGMAS * error)


@njit(cache=True)
def spread_factor(floor: np.ndarray, samples: float) -> float:
    """``samples`` < 0: unknown."""
    return min(SPREAD_FACTOR, _sampling_bound(floor, samples))


@njit(cache=True)
def holding_spread_factor(floor: np.ndarray, samples: float) -> float:
    """What a standstill already declared may show before its spread of |a| ends it: the floor's spread by
    :data:`SPREAD_SIGMAS` standard errors of the ratio however large (at 10 Hz a window holds 30 samples and
    the floor 22: 1.49), never less than :func:`spread_factor`. The cap that keeps a smooth cruise from being
    taken for a standstill is for entering one; once standing, the filter's speed is known to be nil."""
    return max(SPREAD_FACTOR, _sampling_bound(floor, samples))


@njit(cache=True)
def spread_threshold(absolute: float, has_floor: bool, floor: np.ndarray, samples: float) -> float:
    return max(absolute, spread_factor(floor, samples) * floor[F_ACCEL_NORM_STD]) if has_floor else absolute


@njit(cache=True)
def strict_spread_threshold(absolute: float, has_floor: bool, floor: np.ndarray, samples: float) -> float:
    return spread_factor(floor, samples) * floor[F_ACCEL_NORM_STD] if has_floor else QUIET_FRACTION * absolute


# ------------------------------------------------------------ the still stretch

@njit(cache=True)
def stretch_block_s(still: np.ndarray, has_floor: bool, floor: np.ndarray) -> float:
    return floor_window_s(floor, still) if has_floor else still[S_WINDOW]


@njit(cache=True)
def stretch_reset(s: np.ndarray) -> None:
    moments_reset(s, STRETCH)
    moments_reset(s, BLOCK_MEANS)
    moments_reset(s, BLOCK)
    s[BROKEN] = 0.0


@njit(cache=True)
def stretch_still_span(s: np.ndarray, gyro_bias: np.ndarray, rate_tolerance: float) -> float:
    """How long the stretch has stood, s; 0 if its mean rate is further than ``rate_tolerance`` from the bias."""
    if s[STRETCH + _N] == 0:
        return 0.0
    acc = 0.0
    for i in range(3):
        d = moments_mean(s, STRETCH, 3 + i) - gyro_bias[i]
        acc += d * d
    return 0.0 if math.sqrt(acc) > rate_tolerance else moments_span(s, STRETCH)


@njit(cache=True)
def _quiet(s: np.ndarray, o: int, still: np.ndarray, has_floor: bool, floor: np.ndarray, start: bool,
           strict: bool) -> bool:
    n = s[o + _N]
    if strict:
        return moments_norm_std(s, o) < strict_spread_threshold(still[S_ACCEL_STD], has_floor, floor, n)
    if has_floor:
        limit = spread_threshold(still[S_ACCEL_STD], has_floor, floor, n)
    else:
        limit = max(still[S_ACCEL_STD], still[S_MAX_VIBRATION]) if start else still[S_ACCEL_STD]
    return moments_norm_std(s, o) <= limit


@njit(cache=True)
def _agrees(s: np.ndarray, still: np.ndarray, has_floor: bool, floor: np.ndarray, start: bool) -> bool:
    """Block and stretch means agree to within the configured thresholds or what the noise allows."""
    gyro_d = 0.0
    accel_d = 0.0
    for i in range(3):
        d = moments_mean(s, BLOCK, i) - moments_mean(s, STRETCH, i)
        accel_d += d * d
        d = moments_mean(s, BLOCK, 3 + i) - moments_mean(s, STRETCH, 3 + i)
        gyro_d += d * d
    block_n, stretch_n = s[BLOCK + _N], s[STRETCH + _N]
    if has_floor:
        scale = math.sqrt(1.0 + block_n / max(stretch_n, 1.0))
        span = moments_span(s, BLOCK)
        gyro_error = floor_mean_error(floor, floor[F_GYRO_BLOCK_NORM], span) * scale
        accel_error = floor_mean_error(floor, floor[F_ACCEL_BLOCK_NORM], span) * scale
    elif start:
        # the standard error of the difference of two means, from their own spreads; the gyro may loosen
        # only so far (a turn must not pass for an idling engine)
        gyro_e = 0.0
        accel_e = 0.0
        for i in range(3):
            e = moments_var(s, BLOCK, i) / max(block_n, 1.0) + moments_var(s, STRETCH, i) / max(stretch_n, 1.0)
            accel_e += e
            e = (moments_var(s, BLOCK, 3 + i) / max(block_n, 1.0)
                 + moments_var(s, STRETCH, 3 + i) / max(stretch_n, 1.0))
            gyro_e += e
        gyro_error = min(math.sqrt(gyro_e), still[S_GYRO_RATE] / MEAN_SIGMAS * 2.0)
        accel_error = math.sqrt(accel_e)
    else:
        gyro_error = accel_error = 0.0
    return (math.sqrt(gyro_d) <= mean_threshold(still[S_GYRO_RATE], gyro_error)
            and math.sqrt(accel_d) <= mean_threshold(still[S_LINEAR_ACCEL], accel_error))


@njit(cache=True)
def _add_block_mean(s: np.ndarray) -> None:
    accel = np.empty(3)
    gyro = np.empty(3)
    for i in range(3):
        accel[i] = moments_mean(s, BLOCK, i)
        gyro[i] = moments_mean(s, BLOCK, 3 + i)
    moments_add(s, BLOCK_MEANS, s[BLOCK + _T1], accel, gyro)


@njit(cache=True)
def stretch_add(s: np.ndarray, still: np.ndarray, has_floor: bool, floor: np.ndarray, start: bool, strict: bool,
                t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
    """One sample into a still stretch (:class:`imu_velocity.calibration.StillStretch`)."""
    moments_add(s, BLOCK, t, accel, gyro)
    if moments_span(s, BLOCK) >= stretch_block_s(still, has_floor, floor):
        _judge_block(s, still, has_floor, floor, start, strict)


@njit(cache=True)
def stretch_flush(s: np.ndarray, still: np.ndarray, has_floor: bool, floor: np.ndarray, start: bool,
                  strict: bool) -> None:
    """The open block judged as it is (the samples have ended): at least :data:`MIN_WINDOW_SAMPLES` of them and half
    a block long, else left open."""
    if s[BLOCK + _N] >= MIN_WINDOW_SAMPLES and moments_span(s, BLOCK) >= 0.5 * stretch_block_s(still, has_floor, floor):
        _judge_block(s, still, has_floor, floor, start, strict)


@njit(cache=True)
def _judge_block(s: np.ndarray, still: np.ndarray, has_floor: bool, floor: np.ndarray, start: bool,
                 strict: bool) -> None:
    """The open block joins the stretch, or the stretch starts over from it (or from nothing)."""
    had = s[STRETCH + _N] > 0
    agrees = had and _agrees(s, still, has_floor, floor, start)
    if agrees:
        moments_merge(s, STRETCH, s, BLOCK)
        if _quiet(s, STRETCH, still, has_floor, floor, start, strict):
            _add_block_mean(s)
            moments_reset(s, BLOCK)
            return
    s[MOVED_OFF] = 1.0 if had and not agrees else 0.0
    quiet_block = _quiet(s, BLOCK, still, has_floor, floor, start, strict)
    if s[STRETCH + _N] > 0 or not quiet_block:
        s[BROKEN] += 1
    moments_reset(s, STRETCH)
    moments_reset(s, BLOCK_MEANS)
    if quiet_block:
        moments_merge(s, STRETCH, s, BLOCK)
        _add_block_mean(s)
    moments_reset(s, BLOCK)


# ------------------------------------------------------------ the still detector's window

@njit(cache=True)
def detector_window_s(still: np.ndarray, has_floor: bool, floor: np.ndarray) -> float:
    return floor_window_s(floor, still) if has_floor else still[S_WINDOW]


@njit(cache=True)
def _detector_span(times: np.ndarray, head_count: np.ndarray) -> float:
    head, count = head_count[0], head_count[1]
    return times[(head + count - 1) % times.size] - times[head] if count else 0.0


@njit(cache=True)
def detector_full(times: np.ndarray, head_count: np.ndarray, still: np.ndarray, has_floor: bool,
                  floor: np.ndarray) -> bool:
    return (head_count[1] >= MIN_WINDOW_SAMPLES
            and _detector_span(times, head_count) >= 0.8 * detector_window_s(still, has_floor, floor))


@njit(cache=True)
def _over(value: float, threshold: float) -> float:
    if threshold > 0:
        return value / threshold
    return math.inf


@njit(cache=True)
def detector_excess(times: np.ndarray, sums: np.ndarray, head_count: np.ndarray, still: np.ndarray,
                    has_floor: bool, floor: np.ndarray, standing: bool = False) -> float:
    """How far the detector's window is from standing: the largest of its three statistics (spread of |a|,
    mean rate, mean gravity-free acceleration) over its threshold; below 1 is still, inf before the window
    fills. ``standing``: a standstill already declared, whose spread may reach :func:`holding_spread_factor`."""
    if not detector_full(times, head_count, still, has_floor, floor):
        return math.inf
    n = float(head_count[1])
    m0, m1 = sums[0] / n, sums[1] / n
    std = math.sqrt(max(m1 - m0 * m0, 0.0))
    span = _detector_span(times, head_count)
    rate_error = floor_mean_error(floor, floor[F_GYRO_BLOCK_NORM], span) if has_floor else 0.0
    accel_error = floor_mean_error(floor, floor[F_ACCEL_BLOCK_NORM], span) if has_floor else 0.0
    rate2 = 0.0
    linear2 = 0.0
    for i in range(3):
        r = sums[2 + i] / n
        a = sums[5 + i] / n
        rate2 += r * r
        linear2 += a * a
    spread_limit = spread_threshold(still[S_ACCEL_STD], has_floor, floor, n)
    if standing and has_floor:
        spread_limit = max(still[S_ACCEL_STD], holding_spread_factor(floor, n) * floor[F_ACCEL_NORM_STD])
    return max(_over(std, spread_limit),
               _over(math.sqrt(rate2), mean_threshold(still[S_GYRO_RATE], rate_error)),
               _over(math.sqrt(linear2), mean_threshold(still[S_LINEAR_ACCEL], accel_error)))


@njit(cache=True)
def detector_is_still(times: np.ndarray, sums: np.ndarray, head_count: np.ndarray, still: np.ndarray,
                      has_floor: bool, floor: np.ndarray) -> bool:
    """The still detector's verdict on its window (:class:`imu_velocity.standstill.StillDetector`)."""
    return detector_excess(times, sums, head_count, still, has_floor, floor) < 1.0
