"""Two-filter smoothing of the strapdown estimate, stop by stop (IMU only).

The filter runs forward over the samples as they come. When the vehicle
drives off after a stop of at least ``smoothing.stop_duration_s`` (a still
stretch of the samples, as the still-start calibration sees one), the samples
since the previous stop, up to the last still one, are run once more,
time-reversed (time and rates negated, specific force unchanged: the vehicle
drives backwards from this stop), by a fresh filter that calibrates on the stop. At each sample the two
passes' estimates of what they share (vehicle-frame velocity, tilt, biases:
:meth:`StrapdownEstimator.shared_state`), each built from the samples on its
side only, are combined by their covariances. Heading is the forward pass's;
the path is the integral of the combined velocity, continued from the end of
the previous segment.

The same code smooths a whole recording offline (method ``kalman`` of
``imu-velocity compare``) and a drive live, in a worker process of the
estimator node (``smoothed/path``, :mod:`imu_velocity.smoother_worker`): after
the final stop both give the same path.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from .calibration import StillStretch
from .config import EstimatorConfig
from .error_state import BG, SHARED_SIZE, SHARED_TIME_REVERSAL
from .integration import cumulative_trapezoid
from .rotation import rotate_planar
from .strapdown import Estimate, StrapdownEstimator
from .types import path_length

__all__ = ['SmoothedSegment', 'StopSmoother', 'smooth_samples', 'smoothing_config']

SHARED_PERIOD_S = 0.02
"""The forward pass keeps its shared state at most this often; the correction is interpolated between."""

FAULTED_DOUBT = 100.0
"""a faulty pass's shared covariance is taken this many times wider in the combination"""

_MOVING_SPEED = 0.2
"""m/s: a segment ends at a stop only if the vehicle moved faster than this since the last one"""
# a row: t, accel (3), gyro (3), then the forward estimate
_T, _VB, _HEADING, _ACCEL, _STILL, _CALIBRATING = 7, slice(8, 10), 10, slice(11, 14), 14, 15
_ROW = 16


@dataclass
class SmoothedSegment:
    """The smoothed path from one stop (or the start) to the next (or the end of the data)."""

    t: np.ndarray
    xy: np.ndarray
    velocity: np.ndarray
    """odom-frame (x, y) velocity, m/s"""
    heading: np.ndarray
    accel: np.ndarray
    """the forward pass's gravity-free body acceleration"""
    still: np.ndarray
    ends_at_stop: bool
    counters: dict[str, float] = field(default_factory=dict)
    """the backward pass's counters"""

    @property
    def distance(self) -> float:
        return path_length(self.xy)

    def poses(self, period_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, xy, heading) thinned to the first sample of each ``period_s``, and the last one."""
        slot = np.floor((self.t - self.t[0]) / period_s)
        keep = np.flatnonzero(np.concatenate([[True], slot[1:] != slot[:-1]]))
        if keep[-1] != self.t.size - 1:
            keep = np.append(keep, self.t.size - 1)
        return self.t[keep], self.xy[keep], self.heading[keep]


def smoothing_config(config: EstimatorConfig) -> EstimatorConfig:
    """The estimator config both passes run with: the constraint stds of ``config.smoothing``."""
    config = copy.deepcopy(config)
    config.nhc.lateral_sigma = config.smoothing.nhc_lateral_sigma
    config.nhc.vertical_sigma = config.smoothing.nhc_vertical_sigma
    return config


def _assign_in_place(target: object, source: object) -> None:
    """Copy every value of config ``source`` into ``target``, keeping target's nested objects
    (the filter's still detector and spike gate hold them)."""
    for f in dataclasses.fields(source):
        value = getattr(source, f.name)
        if dataclasses.is_dataclass(value):
            _assign_in_place(getattr(target, f.name), value)
        else:
            setattr(target, f.name, value)


class _Rows:
    """An append-only float table kept in one growing array (a long drive is millions of rows)."""

    def __init__(self, width: int) -> None:
        self._data = np.empty((1024, width))
        self.n = 0

    def append(self, row: np.ndarray) -> None:
        if self.n == len(self._data):
            self._data = np.concatenate([self._data, np.empty_like(self._data)])
        self._data[self.n] = row
        self.n += 1

    def view(self) -> np.ndarray:
        return self._data[:self.n]


@dataclass
class _Backward:
    shared: np.ndarray
    covariance: np.ndarray
    started_still: bool
    counters: dict[str, float]
    faulted: np.ndarray
    """per shared state: whether the pass was faulty there"""


class StopSmoother:
    """Feed samples with :meth:`add`; each stop returns the smoothed segment since the previous one."""

    def __init__(self, config: EstimatorConfig) -> None:
        self.config = smoothing_config(config)
        self.forward = StrapdownEstimator(self.config, smoother_pass=True)
        self.segments: list[SmoothedSegment] = []
        self._end: tuple[float, np.ndarray, np.ndarray] | None = None
        # stops are found the way the backward pass's still-start calibration will see them, from the
        # samples alone: the forward filter's own detector misses a stop it reaches with a tilt error
        self._standing = StillStretch(self.config.still)
        self._start_segment()

    def reconfigure(self, config: EstimatorConfig) -> None:
        """New settings from the next sample on (a node's parameters changed)."""
        _assign_in_place(self.config, smoothing_config(config))

    def _start_segment(self) -> None:
        self._rows = _Rows(_ROW)
        self._track = _SharedTrack()
        self._moved = False
        self._broken_at_start = self._standing.broken
        self._stop: tuple[float, float] | None = None
        """(first, last) sample time of the stop that will end this segment, once it is long enough"""

    def add(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> SmoothedSegment | None:
        """One sample; at a stop, the segment it ends."""
        row = np.full(_ROW, np.nan)
        row[0], row[1:4], row[4:7] = t, accel, gyro
        estimate = self.forward.update(t, accel, gyro)
        if estimate is not None:
            _record(row, estimate)
            self._track.add(self._rows.n, self.forward, estimate)
        self._rows.append(row)
        self._standing.floor = self.forward.noise_floor
        self._standing.add(t, accel, gyro)
        if estimate is None or estimate.calibrating:
            return None
        stretch = self._standing.stretch
        if self._stop is not None and (stretch.n == 0 or stretch.t0 != self._stop[0]):
            # driving off: the segment ends with the stop's last still sample, so its backward pass
            # calibrates on the whole stop
            end = self._stop[1]
            return self._close(ends_at_stop=True, upto=int(np.searchsorted(self._rows.view()[:, 0], end,
                                                                           side='right')))
        # moving: the samples broke the still stretch and the filter saw speed
        self._moved = self._moved or (self._standing.broken > self._broken_at_start
                                      and float(np.linalg.norm(estimate.velocity_body)) > _MOVING_SPEED)
        # the forward pass must agree it stands: on a noisy or averaged sensor a steady cruise looks like
        # standing to the samples, not to a filter that knows its speed
        if self._moved and self._standing_for() >= self.config.smoothing.stop_duration_s and estimate.still:
            self._stop = (stretch.t0, stretch.t1)
        elif self._stop is None and t - self._rows.view()[0, 0] > self.config.smoothing.max_segment_s:
            # no stop for too long: what is held so far goes as the forward pass alone (as a drive that
            # ends moving does), and the next segment starts here
            return self._close(ends_at_stop=False)
        return None

    def _standing_for(self) -> float:
        """How long the samples have been one still stretch, not turning (s)."""
        return self._standing.still_span(self.forward.bg, self.forward.turn_tolerance)

    def finish(self) -> SmoothedSegment | None:
        """The end of the data: smooth what is left if it ends standing long enough for the backward
        pass to calibrate; otherwise (it ends moving: steady cruise would pass for standing) that
        segment is the forward pass alone."""
        if self._rows.n == 0:
            return None
        return self._close(ends_at_stop=self._stop is not None
                           or self._standing_for() >= self.config.calibration.duration_s)

    def _close(self, ends_at_stop: bool, upto: int | None = None) -> SmoothedSegment:
        """Smooth the rows before ``upto`` (all of them by default); the rest start the next segment."""
        everything = self._rows.view()
        upto = len(everything) if upto is None else upto
        rows = everything[:upto]
        track, after = self._track.split(upto)
        started_still = self.forward.started_still
        if ends_at_stop and not self.segments and track.started_still is False:
            rows, track = self._rerun_knowing_the_stop(rows)
            started_still = track.started_still
        at, q_f, c_f, faulted_f = track.arrays()
        still = (rows[:, _STILL] == 1.0) & (rows[:, _CALIBRATING] != 1.0)
        if ends_at_stop:
            backward = self._backward(rows, at, _without_late_ends(still, rows[:, 0], self.forward.late_window_s))
        else:
            backward = _Backward(np.full_like(q_f, np.nan), np.full_like(c_f, np.nan), False, {},
                                 np.zeros(at.size, dtype=bool))
        fused = _combine(q_f, c_f, backward, started_still, faulted_f)
        segment = self._path(rows, at, fused, ends_at_stop, backward.counters)
        self.segments.append(segment)
        self._carry_over(everything[upto:].copy(), after)
        return segment

    def _carry_over(self, rows: np.ndarray, track: _SharedTrack) -> None:
        """Start the next segment with the rows (and their shared states) that came after the stop."""
        self._start_segment()
        self._track = track
        for row in rows:
            self._rows.append(row)

    def _rerun_knowing_the_stop(self, rows: np.ndarray) -> tuple[np.ndarray, _SharedTrack]:
        """A drive that started moving, run forward once more to its first stop, knowing from the start the
        gyro bias about the level axes that the stop shows. The first run had to learn the bias while
        driving, and the tilt it gathered meanwhile (a degree a second from a 1 deg/s bias) stays: no car
        constraint sees a pitch error, and it becomes forward acceleration."""
        bias, covariance = self._stop_gyro_bias(rows)
        estimator = StrapdownEstimator(self.config, smoother_pass=True)
        rows = rows.copy()
        rows[:, 7:] = np.nan
        track = _SharedTrack()
        told = False
        for n, row in enumerate(rows):
            e = estimator.update(float(row[0]), row[1:4], row[4:7])
            if not told and estimator.initialised:
                told = True
                walk = self.config.noise.gyro_bias_random_walk**2 * float(rows[-1, 0] - row[0])
                estimator.take_gyro_bias(bias, covariance + np.eye(3) * walk)
            if e is not None:
                _record(row, e)
                track.add(n, estimator, e)
        return rows, track

    def _stop_gyro_bias(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The gyro bias about the level axes from the mean rate over the stop that ends ``rows`` (a steady
        cruise that passed for one has no roll or pitch rate either), about the vertical the forward pass's;
        and its covariance."""
        first, last = self._stop if self._stop is not None else (self._standing.stretch.t0,
                                                                  self._standing.stretch.t1)
        stop = rows[(rows[:, 0] >= first) & (rows[:, 0] <= last)]
        up = stop[:, 1:4].mean(axis=0)
        up /= np.linalg.norm(up)
        vertical = np.outer(up, up)
        level = np.eye(3) - vertical
        forward = self.forward
        bias = level @ stop[:, 4:7].mean(axis=0) + vertical @ forward.bg
        covariance = (level @ np.diag(stop[:, 4:7].var(axis=0) / len(stop)) @ level
                      + vertical @ forward.P[BG, BG] @ vertical)
        return bias, covariance

    def _backward(self, rows: np.ndarray, at: np.ndarray, known_still: np.ndarray) -> _Backward:
        n = len(rows)
        t = rows[:, 0]
        t_back = t[0] + (t[-1] - t[::-1])
        accel, gyro = rows[::-1, 1:4], -rows[::-1, 4:7]
        still_back = known_still[::-1]
        # calibrating on the stop at the end of the segment, or not at all (the still stretch grows in
        # whole detector windows, so it needs up to two more to span the calibration time)
        c = self.config
        config = replace(c, initial_speed=0.0, calibration=replace(
            c.calibration, max_wait_s=c.calibration.duration_s + 2.0 * self._standing.block_s))
        estimator = StrapdownEstimator(config, time_reversed=True, smoother_pass=True)
        m = SHARED_SIZE
        shared = np.full((at.size, m), np.nan)
        covariance = np.full((at.size, m, m), np.nan)
        faulted = np.zeros(at.size, dtype=bool)
        slot = np.full(n, -1)
        slot[n - 1 - at] = np.arange(at.size)
        for i in range(n):
            e = estimator.update(float(t_back[i]), accel[i], gyro[i], bool(still_back[i]))
            if e is not None and slot[i] >= 0 and not e.calibrating:
                shared[slot[i]], covariance[slot[i]] = _weighed_shared_state(estimator, e)
                faulted[slot[i]] = e.fault is not None
        return _Backward(shared, covariance, estimator.started_still, estimator.counters.as_dict(), faulted)

    def _path(self, rows: np.ndarray, at: np.ndarray, fused: np.ndarray, ends_at_stop: bool,
              counters: dict[str, float]) -> SmoothedSegment:
        kept = np.isfinite(rows[:, _T])
        t = rows[kept, _T]
        velocity = np.nan_to_num(rows[kept, _VB])
        known = np.isfinite(fused[:, 0])
        if known.any():  # a segment inside the still-start calibration has nothing to combine
            correction = fused[known] - np.nan_to_num(rows[at[known], _VB])
            velocity = velocity + np.stack([np.interp(t, rows[at[known], 0], correction[:, j]) for j in range(2)],
                                           axis=1)
        heading = rows[kept, _HEADING]
        world = rotate_planar(heading, velocity)
        start_xy = np.zeros(2)
        if self._end is not None and t.size:
            end_t, end_xy, end_velocity = self._end
            start_xy = end_xy + 0.5 * (end_velocity + world[0]) * (t[0] - end_t)
        xy = cumulative_trapezoid(t - t[0], world) + start_xy if t.size else np.zeros((0, 2))
        if t.size:
            self._end = (float(t[-1]), xy[-1].copy(), world[-1].copy())
        return SmoothedSegment(t, xy, world, heading, rows[kept, _ACCEL], rows[kept, _STILL] == 1.0,
                               ends_at_stop, counters)


def _record(row: np.ndarray, e: Estimate) -> None:
    """A pass's estimate into its sample's row."""
    row[_T] = e.t
    row[_VB] = e.velocity_body[:2]
    row[_HEADING] = e.heading
    row[_ACCEL] = e.accel_body
    row[_STILL] = e.still
    row[_CALIBRATING] = e.calibrating


class _SharedTrack:
    """A forward pass's shared state (and its covariance, and whether the pass was faulty) at most every
    :data:`SHARED_PERIOD_S`, with the row each belongs to."""

    def __init__(self, last: float = -math.inf) -> None:
        self.index: list[int] = []
        self.state: list[np.ndarray] = []
        self.covariance: list[np.ndarray] = []
        self.faulted: list[bool] = []
        self.last = last
        self.started_still: bool | None = None
        """whether the pass had started still when it first kept a state"""

    def add(self, row: int, estimator: StrapdownEstimator, e: Estimate) -> None:
        if e.calibrating or e.t - self.last < SHARED_PERIOD_S * 0.999:
            return
        if self.started_still is None:
            self.started_still = estimator.started_still
        self.last = e.t
        q, c = _weighed_shared_state(estimator, e)
        self.index.append(row)
        self.state.append(q)
        self.covariance.append(c)
        self.faulted.append(e.fault is not None)

    def split(self, upto: int) -> tuple[_SharedTrack, _SharedTrack]:
        """The states of rows before ``upto``, and those after (their rows renumbered from ``upto``)."""
        before, after = _SharedTrack(self.last), _SharedTrack(self.last)
        before.started_still = self.started_still
        for i, q, c, f in zip(self.index, self.state, self.covariance, self.faulted):
            part, row = (before, i) if i < upto else (after, i - upto)
            part.index.append(row)
            part.state.append(q)
            part.covariance.append(c)
            part.faulted.append(f)
        return before, after

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(row index, shared state, covariance, faulted) as arrays."""
        m = SHARED_SIZE
        return (np.array(self.index, dtype=int), np.array(self.state).reshape(-1, m),
                np.array(self.covariance).reshape(-1, m, m), np.array(self.faulted, dtype=bool))


def _weighed_shared_state(estimator: StrapdownEstimator, e: Estimate) -> tuple[np.ndarray, np.ndarray]:
    """A pass's shared state and the covariance the combination weighs it by. A pass its health monitor
    has found faulty counts for little: its covariance no longer describes its error, so it is widened by
    :data:`FAULTED_DOUBT` (tilt and biases as well as velocity, which the fault itself widens)."""
    q, c = estimator.shared_state()
    return q, (c * FAULTED_DOUBT if e.fault is not None else c)


def _combine(q_f: np.ndarray, c_f: np.ndarray, backward: _Backward, forward_started_still: bool,
             faulted_f: np.ndarray) -> np.ndarray:
    """Vehicle-frame (forward, lateral) velocity at the shared-state instants: the two passes'
    shared states combined by their covariances (NaN where neither pass has one)."""
    flip = SHARED_TIME_REVERSAL
    q_b = backward.shared * flip
    c_b = backward.covariance * np.outer(flip, flip)
    fused = np.full((q_f.shape[0], 2), np.nan)
    known_f, known_b = np.isfinite(q_f[:, 0]), np.isfinite(q_b[:, 0])
    both = known_f & known_b
    fused[both] = _fuse(q_f[both], c_f[both], q_b[both], c_b[both])[:, 0:2]
    _velocities_alone(fused, both & (faulted_f | backward.faulted), q_f, c_f, q_b, c_b)
    # where one pass is still calibrating it knows the vehicle stands (if its start was still);
    # otherwise the other pass is all there is
    only_f = known_f & ~known_b
    only_b = known_b & ~known_f
    fused[only_f] = 0.0 if backward.started_still else q_f[only_f, 0:2]
    fused[only_b] = 0.0 if forward_started_still else q_b[only_b, 0:2]
    return fused


def _velocities_alone(fused: np.ndarray, where: np.ndarray, q_f: np.ndarray, c_f: np.ndarray, q_b: np.ndarray,
                      c_b: np.ndarray) -> None:
    """Where a faulty pass's combination left the span of the two passes' velocities, combine the velocities
    alone, by their own covariances. A faulty pass's covariance no longer describes its error, and through
    the cross-covariances of the whole shared state (tilt, biases) the combination can land far from both
    (35 m/s where the passes said 3 and 0.7, at the join of two drives)."""
    v_f, v_b = q_f[where][:, 0:2], q_b[where][:, 0:2]
    outside = np.any((fused[where] < np.minimum(v_f, v_b) - 1e-9) | (fused[where] > np.maximum(v_f, v_b) + 1e-9),
                     axis=1)
    if not outside.any():
        return
    idx = np.flatnonzero(where)[outside]
    fused[idx] = _fuse(q_f[idx][:, 0:2], c_f[idx][:, 0:2, 0:2], q_b[idx][:, 0:2], c_b[idx][:, 0:2, 0:2])


def _fuse(q_f: np.ndarray, c_f: np.ndarray, q_b: np.ndarray, c_b: np.ndarray) -> np.ndarray:
    """Two estimates of the same rows combined by their covariances (information form), row by row."""
    eye = np.eye(q_f.shape[1]) * 1e-12
    info_f, info_b = np.linalg.inv(c_f + eye), np.linalg.inv(c_b + eye)
    return np.linalg.solve(info_f + info_b, info_f @ q_f[:, :, None] + info_b @ q_b[:, :, None])[:, :, 0]


def _without_late_ends(still: np.ndarray, t: np.ndarray, window_s: float) -> np.ndarray:
    """The still flags without the last window of each still stretch: the windowed detector says
    'moving' up to a window late (the filter undoes those updates; its flags do not show it)."""
    out = still.copy()
    ends = np.flatnonzero(still[:-1] & ~still[1:])
    for end in ends:
        start = end
        while start > 0 and still[start - 1] and t[end] - t[start - 1] <= window_s:
            start -= 1
        out[start:end + 1] = False
    return out


def smooth_samples(t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, config: EstimatorConfig,
                   progress: Callable[[int], None] | None = None) -> StopSmoother:
    """A whole recording through a :class:`StopSmoother`, finished: its ``segments`` are the path."""
    smoother = StopSmoother(config)
    for i in range(t.size):
        smoother.add(float(t[i]), accel[i], gyro[i])
        if progress is not None and i % 2000 == 0:
            progress(i)
    smoother.finish()
    return smoother
