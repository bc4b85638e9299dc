"""The strapdown filter's per-sample path, compiled (numba): one accepted sample through the running
filter, and a loop of them over a whole recording.

:func:`advance` is :meth:`imu_velocity.strapdown.StrapdownEstimator.update` for a filter that has
started: the saturation and spike tests, the late-ZUPT rollback's memory, propagation, the still detector,
the zero-velocity and non-holonomic updates (gated, :func:`correct`), the health watch. What it cannot
finish alone (a re-initialisation, a start that was not still learning its noise floor, a new floor at a stop)
it returns as a code, and the Python around it finishes the sample; :func:`write_row` is a sample's estimate as a
row (``R_*``). The loop over a recording is :mod:`imu_velocity.filter_loop`'s. Everything works on :class:`~imu_velocity.filter_layout.FilterArrays`
and the packed settings; ``NUMBA_DISABLE_JIT=1`` runs the same functions uncompiled, the reference the
tests hold them to. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .filter_layout import (C_ACCEL_DENSITY, C_ACCEL_RANGE, C_ACCEL_WALK, C_GATE1, C_GATING, C_GYRO_DENSITY,
                            C_GYRO_RANGE, C_GYRO_WALK, C_HEALTH, C_MAX_DT, C_MAX_REJECTIONS, C_NHC, C_NHC_LATERAL,
                            C_NHC_LEVEL_TILT_DEG, C_NHC_MIN_SPEED, C_NHC_MOVING_LEVEL_TILT_DEG, C_NHC_PERIOD,
                            C_NHC_VERTICAL, C_NIS_WINDOW,
                            C_HOLD_EXCESS, C_LOST_ENTRY, C_STILL, C_STILL_END, C_STILL_MAX_SPEED, C_ZUPT,
                            C_ZUPT_SIGMA, K_GAPS, K_GATED,
                            K_NHC_UPDATES, K_REJECTIONS, K_SATURATED, K_SPIKES_CLIPPED, K_STILL,
                            K_ZUPT_ROLLBACKS, K_ZUPT_UPDATES, N_ERR, U_NHC, U_ZARU, U_ZUPT, X_ACCEL_DENSITY,
                            X_GYRO_DENSITY, X_HAS_FLOOR, X_INITIALISED, X_LAST_NHC, X_LAST_STILL, X_LEVER,
                            X_FAULT, X_MOVING_EVIDENCE, X_NHC_COUNT, X_REPLAYING, X_SMOOTHER_PASS, X_STARTED_STILL,
                            X_STILL_UNTIL, X_T,
                            FilterArrays, arrays_view, detector_window_of,
                            late_window_of, speed_of, vehicle_velocity_of)
from .health import health_innovation
from .kernels import window_push
from .measurements import nhc_measurement, zero_rate, zero_velocity
from .floor_tracking import floor_due
from .mount_alignment import align_mount
from .recovery import NO_ACTION, watch
from .rollback import has_room, remember, restore
from .spike_gate import spike_gate_apply, spike_gate_reset
from .standstill_kernels import MIN_WINDOW_SAMPLES, detector_excess, detector_full
from .strapdown_kernels import apply_update, innovation_distance, propagate, saturation_doubt, vehicle_motion
from .types import GRAVITY

__all__ = ['DONE', 'LEARN', 'NEEDS_PYTHON', 'NEW_FLOOR', 'ROW_SIZE', 'advance', 'correct', 'correct_in', 'has_room_in',
           'write_row']

DONE = 0
"""the sample is done (codes 1, 2 are :mod:`imu_velocity.recovery`'s re-initialisations)"""
LEARN = 3
"""a start that was not still: the sample is done but for learning the noise floor (Python)"""
NEEDS_PYTHON = 4
"""(:mod:`imu_velocity.filter_loop`) the sample was not started: the Python path takes it"""
NEW_FLOOR = 7
"""the sample is done but for taking the ``relearn`` stretch's floor (:mod:`imu_velocity.floor_tracking`; codes 5, 6
are :mod:`imu_velocity.stop_finder`'s)"""

(R_T, R_P, _R_P1, _R_P2, R_HEADING, R_VW, _R_VW1, _R_VW2, R_VB, _R_VB1, _R_VB2, R_YAW_RATE, R_ACCEL,
 _R_A1, _R_A2, R_STILL, R_CALIBRATING, R_FAULT, ROW_SIZE) = range(19)
"""a row of the loop's output: t, position (3), heading, world velocity (3), vehicle-frame velocity (3),
yaw rate, gravity-free vehicle acceleration (3), still, calibrating, fault (0/1)"""


@njit(cache=True, inline='always')
def noise_q(a: FilterArrays, cfg: np.ndarray, dt: float) -> np.ndarray:
    """The process noise of a ``dt`` step (diagonal), at least what the still start measured."""
    s = a.scalars
    q = np.zeros(N_ERR)
    accel = max(cfg[C_ACCEL_DENSITY], s[X_ACCEL_DENSITY]) ** 2 * dt
    gyro = max(cfg[C_GYRO_DENSITY], s[X_GYRO_DENSITY]) ** 2 * dt
    for i in range(3):
        q[3 + i] = accel
        q[6 + i] = gyro
        q[9 + i] = cfg[C_ACCEL_WALK] ** 2 * dt
        q[12 + i] = cfg[C_GYRO_WALK] ** 2 * dt
        q[15 + i] = 1e-12 * dt
    return q


@njit(cache=True, inline='always')
def inflate(a: FilterArrays, cfg: np.ndarray, dt: float) -> None:
    """A gap: the covariance grows by the process noise of its length."""
    q = noise_q(a, cfg, dt)
    for i in range(N_ERR):
        a.P[i, i] += q[i]


@njit(cache=True, inline='always')
def correct(a: FilterArrays, cfg: np.ndarray, kind: int, innovation: np.ndarray, h: np.ndarray, r: np.ndarray,
            deweight: bool) -> bool:
    """One EKF update, gated on its Mahalanobis distance. Beyond the gate a measurement is rejected (and
    accepted again after ``max_consecutive_rejections`` in a row), or with ``deweight`` applied with its
    covariance scaled up to put it on the gate."""
    m = innovation.size
    p_ht = np.empty((N_ERR, m))
    s_inv = np.empty((m, m))
    d2 = innovation_distance(a.P, h, r, innovation, p_ht, s_inv)
    if cfg[C_GATING]:
        health_innovation(a.scalars, a.nis, a.nis_head_count, int(cfg[C_NIS_WINDOW]), d2, m)
        gate = cfg[C_GATE1 + m - 1]
        if d2 > gate and deweight:
            a.counts[K_GATED + kind] += 1
            r = r * (d2 / gate)
            innovation_distance(a.P, h, r, innovation, p_ht, s_inv)
        elif d2 > gate:
            run_length = a.counts[K_REJECTIONS + kind] + 1
            a.counts[K_REJECTIONS + kind] = run_length
            if run_length < cfg[C_MAX_REJECTIONS]:
                a.counts[K_GATED + kind] += 1
                return False
    a.counts[K_REJECTIONS + kind] = 0
    a.scalars[X_LEVER] += apply_update(a.p, a.v, a.R, a.ba, a.bg, a.mount, a.P, h, r, innovation, p_ht, s_inv)
    return True


@njit(cache=True, inline='always')
def _zupt(a: FilterArrays, cfg: np.ndarray, gyro: np.ndarray) -> None:
    innovation, h, r = zero_velocity(a.v, cfg[C_ZUPT_SIGMA])
    if correct(a, cfg, U_ZUPT, innovation, h, r, False):
        a.counts[K_ZUPT_UPDATES] += 1
    innovation, h, r = zero_rate(gyro, a.bg, a.gyro_sample_var)
    correct(a, cfg, U_ZARU, innovation, h, r, False)


@njit(cache=True, inline='always')
def _nhc(a: FilterArrays, cfg: np.ndarray, mean_body_velocity: np.ndarray, yaw_rate: float) -> None:
    """Mean vehicle-frame (lateral, vertical) velocity and yaw rate over the last period."""
    innovation, h, r = nhc_measurement(a.R, a.v, a.mount, a.scalars[X_LEVER], mean_body_velocity, yaw_rate,
                                       cfg[C_NHC_LATERAL], cfg[C_NHC_VERTICAL], _level_tilt_sigma_deg(a, cfg))
    # a car cannot slide sideways or fly: an innovation past the gate means the filter is off, and dropping
    # the constraint would let it drift further, so it is weakened, not dropped
    if correct(a, cfg, U_NHC, innovation, h, r, True):
        a.counts[K_NHC_UPDATES] += 1


@njit(cache=True, inline='always')
def _level_tilt_sigma_deg(a: FilterArrays, cfg: np.ndarray) -> float:
    """The level prior's std: a start already moving has its own until the first standstill tells it the
    gyro bias (not in a smoother's pass, which is told it from a stop); 0: none."""
    sigma = cfg[C_NHC_LEVEL_TILT_DEG]
    moving = cfg[C_NHC_MOVING_LEVEL_TILT_DEG]
    s = a.scalars
    if moving > 0.0 and not s[X_STARTED_STILL] and not s[X_SMOOTHER_PASS] and a.counts[K_ZUPT_UPDATES] == 0:
        return moving if sigma <= 0.0 else min(sigma, moving)
    return sigma


@njit(cache=True, inline='always')
def _held(a: FilterArrays, cfg: np.ndarray, dt: float, excess: float) -> bool:
    """The detector's verdict from its window's ``excess`` over its thresholds (:func:`detector_excess`).

    On a noisy sensor a standstill ends only when the evidence of moving adds up to a whole window: one
    window mean of an idling engine's noise past its threshold is not a pull-away (the updates of a real one
    are undone by the rollback). Each moving sample counts its ``dt`` times the square of how far past its
    threshold the window is, at most ``still.hold_excess``: a pull-away, whose window mean grows past its
    threshold, ends the standstill in a fraction of the window. A filter that does not know its speed to
    within ``still.max_speed`` enters a standstill only below ``still.lost_entry`` of the thresholds (its own
    speed gate says little then)."""
    s = a.scalars
    entry = 1.0
    if not s[X_LAST_STILL] and math.sqrt(a.P[3, 3] + a.P[4, 4]) > cfg[C_STILL_MAX_SPEED]:
        entry = cfg[C_LOST_ENTRY]
    still = excess < entry
    window = detector_window_of(a, cfg)
    if still or not s[X_LAST_STILL] or not window > cfg[C_STILL]:
        s[X_MOVING_EVIDENCE] = 0.0
        return still
    weight = min(excess, cfg[C_HOLD_EXCESS])
    s[X_MOVING_EVIDENCE] += weight * weight * dt
    return s[X_MOVING_EVIDENCE] < window


@njit(cache=True, inline='always')
def _detect_still(a: FilterArrays, cfg: np.ndarray, t: float, dt: float, accel: np.ndarray,
                  rate: np.ndarray) -> bool:
    """The sample into the still detector's window; its verdict (held while its window fills)."""
    s = a.scalars
    still_cfg = cfg[C_STILL:C_STILL_END]
    has_floor = s[X_HAS_FLOOR] != 0.0
    linear = np.empty(3)
    for i in range(3):
        linear[i] = accel[i] - a.ba[i] + a.R[2, i] * -GRAVITY
    norm = math.sqrt(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2])
    window_push(a.detector_times, a.detector_rows, a.detector_sums, a.detector_head_count, t, norm, rate, linear,
                detector_window_of(a, cfg), MIN_WINDOW_SAMPLES)
    # until its window fills (after the still start, after a gap) the detector holds its last word
    if not detector_full(a.detector_times, a.detector_head_count, still_cfg, has_floor, a.floor):
        return s[X_LAST_STILL] != 0.0
    return _held(a, cfg, dt, detector_excess(a.detector_times, a.detector_sums, a.detector_head_count, still_cfg,
                                              has_floor, a.floor, s[X_LAST_STILL] != 0.0))


@njit(cache=True, inline='always')
def _step(a: FilterArrays, cfg: np.ndarray, t: float, accel: np.ndarray, gyro: np.ndarray, dt: float,
          doubt: np.ndarray, known_still: bool) -> bool:
    """Propagate, detect, update; returns True where a standstill has just ended and its late zero-velocity
    updates are to be undone (:func:`_undo_late_zupts`)."""
    s = a.scalars
    propagate(a.p, a.v, a.R, a.ba, a.bg, a.mount, a.P, accel, gyro, dt, GRAVITY, noise_q(a, cfg, dt), doubt,
              a.accel_body)
    rate = np.empty(3)
    for i in range(3):
        rate[i] = gyro[i] - a.bg[i]
    speed = speed_of(a.v)
    if s[X_REPLAYING]:
        still = False
    else:
        still = _detect_still(a, cfg, t, dt, accel, rate)
        still = (still and speed < cfg[C_STILL_MAX_SPEED]) or known_still
        if s[X_LAST_STILL] and not still and cfg[C_ZUPT]:
            s[X_LAST_STILL] = 0.0
            return True
    s[X_LAST_STILL] = 1.0 if still else 0.0
    if still:
        s[X_STILL_UNTIL] = t
        a.counts[K_STILL] += 1
        if cfg[C_ZUPT]:
            _zupt(a, cfg, gyro)
    elif cfg[C_NHC] and speed > cfg[C_NHC_MIN_SPEED]:
        # the body rocks on its suspension: constrain the mean body velocity over the period, not the
        # instantaneous one
        w = vehicle_velocity_of(a.R, a.v, a.mount)
        a.nhc_sum[0] += w[1]
        a.nhc_sum[1] += w[2]
        a.nhc_sum[2] += a.mount[2, 0] * rate[0] + a.mount[2, 1] * rate[1] + a.mount[2, 2] * rate[2]
        s[X_NHC_COUNT] += 1
        if t - s[X_LAST_NHC] >= cfg[C_NHC_PERIOD]:
            s[X_LAST_NHC] = t
            count = s[X_NHC_COUNT]
            mean = np.empty(2)
            mean[0], mean[1] = a.nhc_sum[0] / count, a.nhc_sum[1] / count
            _nhc(a, cfg, mean, a.nhc_sum[2] / count)
            a.nhc_sum[:] = 0.0
            s[X_NHC_COUNT] = 0.0
    return False


@njit(cache=True, inline='always')
def _undo_late_zupts(a: FilterArrays, cfg: np.ndarray) -> bool:
    """Go back to the state before the rollback's window and run its samples again without zero-velocity
    updates; returns whether there was a window to undo."""
    hc = a.rollback_head_count
    count = hc[1]
    if count < 2:
        return False
    capacity = a.rollback_times.size
    head = hc[0]
    restore(a, a.rollback_states[head])
    a.scalars[X_REPLAYING] = 1.0
    prev = a.rollback_times[head] - (a.rollback_times[(head + 1) % capacity] - a.rollback_times[head])
    for k in range(count):
        slot = (head + k) % capacity
        t = a.rollback_times[slot]
        sample = a.rollback_samples[slot]
        _step(a, cfg, t, sample[0:3], sample[3:6], t - prev if prev < t else 1e-3, sample[6:12], False)
        prev = t
    a.scalars[X_REPLAYING] = 0.0
    return True


@njit(cache=True, inline='always')
def advance(a: FilterArrays, cfg: np.ndarray, t: float, accel: np.ndarray, gyro: np.ndarray, known_still: bool,
            clipped: np.ndarray) -> int:
    """One accepted sample (finite, later than the last) through the running filter; ``clipped`` becomes the
    sample as the filter took it (spikes cut). Returns ``DONE``, or what Python must finish (:mod:`recovery`'s
    re-initialisations, ``LEARN``). The rings must have room (:func:`has_room_for_a_sample`)."""
    s = a.scalars
    dt = t - s[X_T]
    s[X_T] = t
    clipped[:] = accel
    if dt > cfg[C_MAX_DT]:
        a.counts[K_GAPS] += 1
        inflate(a, cfg, dt)
        spike_gate_reset(a)
        a.detector_head_count[:] = 0
        a.detector_sums[:] = 0.0
        return DONE
    # per-axis std of what the sample may be missing, accel then gyro: a clipped reading hides up to half the
    # range again; a spike the gate cut hides what was cut
    doubt_removed = np.zeros(9)
    doubt, removed = doubt_removed[0:6], doubt_removed[6:9]
    if saturation_doubt(accel, gyro, cfg[C_ACCEL_RANGE], cfg[C_GYRO_RANGE], doubt):
        a.counts[K_SATURATED] += 1
    if spike_gate_apply(a.scalars, a.spike_mean, a.spike_var, cfg, accel, dt, clipped, removed):
        a.counts[K_SPIKES_CLIPPED] += 1
        for i in range(3):
            doubt[i] = max(doubt[i], abs(removed[i]))
    remember(a, t, clipped, gyro, doubt, late_window_of(a, cfg))
    if _step(a, cfg, t, clipped, gyro, dt, doubt, known_still):
        if _undo_late_zupts(a, cfg):
            a.counts[K_ZUPT_ROLLBACKS] += 1
    align_mount(a, cfg, gyro)
    if cfg[C_HEALTH]:
        action = watch(a, cfg, t, clipped, gyro)
        if action != NO_ACTION:
            return action
    if s[X_HAS_FLOOR] == 0.0:
        return LEARN
    if floor_due(a, cfg, t, clipped, gyro):
        return NEW_FLOOR
    return DONE


@njit(cache=True, inline='always')
def has_room_for_a_sample(a: FilterArrays, cfg: np.ndarray) -> bool:
    """Whether the still detector's window, the rollback's ring and the NIS ring can take one more sample."""
    return (a.detector_head_count[1] < a.detector_times.size and has_room(a)
            and a.nis.shape[0] > cfg[C_NIS_WINDOW])


@njit(cache=True, inline='always')
def write_row(a: FilterArrays, cfg: np.ndarray, gyro: np.ndarray, row: np.ndarray) -> None:
    """The running filter's estimate for this sample as a row (``R_*``)."""
    s = a.scalars
    # the sensor slides sideways at yaw rate x lever arm in a turn, which base_link (the rear axle) does not;
    # none while standing (the rate is then gyro noise)
    slide_arm = s[X_LEVER] if s[X_INITIALISED] and not s[X_LAST_STILL] else 0.0
    rate = np.empty(3)
    for i in range(3):
        rate[i] = gyro[i] - a.bg[i]
    velocity_body, heading, yaw_rate = vehicle_motion(a.R, a.v, a.mount, rate, slide_arm)
    row[R_T] = s[X_T]
    row[R_HEADING] = heading
    row[R_YAW_RATE] = yaw_rate
    for i in range(3):
        row[R_P + i] = a.p[i]
        row[R_VW + i] = a.v[i]
        row[R_VB + i] = velocity_body[i]
        row[R_ACCEL + i] = a.accel_body[i]
    row[R_STILL] = s[X_LAST_STILL]
    row[R_CALIBRATING] = 0.0
    row[R_FAULT] = 1.0 if s[X_FAULT] else 0.0


# ------------------------------------------------------------ entry points on the arena

@njit(cache=True)
def correct_in(floats: np.ndarray, ints: np.ndarray, layout: np.ndarray, cfg: np.ndarray, kind: int,
               innovation: np.ndarray, h: np.ndarray, r: np.ndarray, deweight: bool) -> bool:
    """:func:`correct` on a filter's arena."""
    return correct(arrays_view(floats, ints, layout), cfg, kind, innovation, h, r, deweight)


@njit(cache=True)
def has_room_in(floats: np.ndarray, ints: np.ndarray, layout: np.ndarray, cfg: np.ndarray) -> bool:
    return has_room_for_a_sample(arrays_view(floats, ints, layout), cfg)
