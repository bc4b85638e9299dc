"""Two-filter smoothing of the strapdown estimate, stop by stop (IMU only).

The filter runs forward over the samples as they come. When the vehicle
drives off after a stop of at least ``smoothing.stop_duration_s`` (a still
stretch of the samples, as the still-start calibration sees one), the samples
since the previous stop, up to the last still one, are run once more,
time-reversed (time and rates negated, specific force unchanged: the vehicle
drives backwards from this stop), by a fresh filter that calibrates on the stop. At each sample the two
passes' estimates of what they share (vehicle-frame velocity, tilt, biases, mount, lever arm:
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
from .error_state import SHARED_SIZE
from .integration import cumulative_trapezoid
from .pass_fusion import BackwardPass, Rows, SharedTrack, combine, weighed, without_late_ends
from .rotation import rotate_planar
from .estimate import Estimate
from .filter_core import R_ACCEL, R_CALIBRATING, R_FAULT, R_HEADING, R_STILL, R_T, R_VB, ROW_SIZE
from .filter_layout import pack_config
from .stop_finder import (CLOSE_AT_STOP, CLOSE_LONG, SEG_STOP0, SEG_STOP1, SHARE_SIZE, SHARED_PERIOD_S, new_segmenter,
                          segment_step_in, start_segment)
from .standstill_kernels import STRETCH_SIZE
from .strapdown import StrapdownEstimator, estimate_row
from .types import path_length

__all__ = ['SmoothedSegment', 'StopSmoother', 'smooth_samples', 'smoothing_config']

# a row: t, accel (3), gyro (3), then the forward estimate (:mod:`imu_velocity.filter_core`'s R_* layout)
_E = 7
_T, _VB, _HEADING, _ACCEL = _E + R_T, slice(_E + R_VB, _E + R_VB + 2), _E + R_HEADING, slice(_E + R_ACCEL, _E + R_ACCEL + 3)
_STILL, _CALIBRATING = _E + R_STILL, _E + R_CALIBRATING
_ROW = _E + ROW_SIZE
CHUNK = 1 << 14
"""samples the batch path (:meth:`StopSmoother.add_many`) and a backward pass run through the compiled loop at a
time (each chunk's rows are a few megabytes)"""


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


class StopSmoother:
    """Feed samples with :meth:`add`; each stop returns the smoothed segment since the previous one. The
    segments are kept in ``segments``, or given to ``on_segment`` as each closes (and not kept: an hour's
    path is hundreds of megabytes)."""

    def __init__(self, config: EstimatorConfig,
                 on_segment: Callable[[SmoothedSegment], None] | None = None) -> None:
        self.config = smoothing_config(config)
        self.forward = StrapdownEstimator(self.config, smoother_pass=True)
        self.segments: list[SmoothedSegment] = []
        self.closed = 0
        """segments closed so far"""
        self._on_segment = on_segment if on_segment is not None else self.segments.append
        self._end: tuple[float, np.ndarray, np.ndarray] | None = None
        # stops are found the way the backward pass's still-start calibration will see them, from the
        # samples alone: the forward filter's own detector misses a stop it reaches with a tilt error
        # (:mod:`imu_velocity.stop_finder`)
        self._seg = new_segmenter()
        self._standing = StillStretch(self.config.still, state=self._seg[:STRETCH_SIZE])
        self._rows = Rows(_ROW)
        self._track = SharedTrack()
        start_segment(self._seg, np.nan)

    def reconfigure(self, config: EstimatorConfig) -> None:
        """New settings from the next sample on (a node's parameters changed)."""
        _assign_in_place(self.config, smoothing_config(config))

    @property
    def _stop(self) -> tuple[float, float] | None:
        """(first, last) sample time of the stop that will end this segment, once it is long enough"""
        first = float(self._seg[SEG_STOP0])
        return None if math.isnan(first) else (first, float(self._seg[SEG_STOP1]))

    def add(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> SmoothedSegment | None:
        """One sample; at a stop, the segment it ends."""
        return self._after(_row(t, accel, gyro, self.forward.update(t, accel, gyro)))

    def _after(self, row: np.ndarray) -> SmoothedSegment | None:
        """A sample the forward pass has taken (``row``): its shared state kept when due, the segment it ends."""
        c = self.config
        shared, covariance, flags = np.empty(SHARED_SIZE), np.empty((SHARED_SIZE, SHARED_SIZE)), np.empty(SHARE_SIZE)
        event, due = segment_step_in(*self.forward._arena, self._seg, pack_config(c), c.smoothing.stop_duration_s,
                                     c.smoothing.max_segment_s, float(row[0]), row[1:4], row[4:7], row[_E:], shared,
                                     covariance, flags)
        if due:
            self._track.extend(np.array([self._rows.n]), shared[None], covariance[None], flags[None])
        self._rows.append(row)
        return self._closed_by(event)

    def _closed_by(self, event: int) -> SmoothedSegment | None:
        if event == CLOSE_AT_STOP:
            end = self._stop[1]
            return self._close(ends_at_stop=True, upto=int(np.searchsorted(self._rows.view()[:, 0], end,
                                                                           side='right')))
        if event == CLOSE_LONG:
            return self._close(ends_at_stop=False)
        return None

    def add_many(self, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray) -> None:
        """A whole recording, as :meth:`add` sample by sample would take it, through the compiled loop
        (:func:`imu_velocity.filter_loop.run_in` with the stop finder) wherever the samples let it; the segments go to
        ``segments`` (or ``on_segment``)."""
        f, c = self.forward, self.config
        t, accel, gyro = (np.ascontiguousarray(x, dtype=float) for x in (t, accel, gyro))
        capacity = int(c.smoothing.max_segment_s / SHARED_PERIOD_S) + 64
        shared, covariance = np.empty((capacity, SHARED_SIZE)), np.empty((capacity, SHARED_SIZE, SHARED_SIZE))
        flags, share_rows, count = np.empty((capacity, SHARE_SIZE)), np.empty(capacity, dtype=np.int64), np.zeros(1, dtype=np.int64)
        no_slots = np.full(0, -1, dtype=np.int64)
        for c0 in range(0, t.size, CHUNK):
            ct, ca, cg = t[c0:c0 + CHUNK], accel[c0:c0 + CHUNK], gyro[c0:c0 + CHUNK]
            out = np.full((ct.size, ROW_SIZE), np.nan)
            known = np.zeros(ct.size, dtype=bool)
            pending = 0

            def flush(end: int) -> None:
                nonlocal pending
                base = self._rows.n
                block = np.empty((end - pending, _ROW))
                block[:, 0], block[:, 1:4], block[:, 4:7], block[:, _E:] = (ct[pending:end], ca[pending:end],
                                                                             cg[pending:end], out[pending:end])
                self._rows.extend(block)
                k = int(count[0])
                self._track.extend(base + share_rows[:k] - pending, shared[:k], covariance[:k], flags[:k])
                count[0] = 0
                pending = end

            def taken_by_python(i: int, estimate: Estimate | None) -> None:
                nonlocal pending
                flush(i)
                self._after(_row(ct[i], ca[i], cg[i], estimate))
                pending = i + 1

            def segment_ends(i: int, event: int) -> None:
                flush(i + 1)
                self._closed_by(event)

            f.drive(ct, ca, cg, known, out, (no_slots, shared, covariance, flags, share_rows, count, self._seg,
                                             c.smoothing.stop_duration_s, c.smoothing.max_segment_s),
                    taken_by_python, segment_ends)
            flush(ct.size)

    def _standing_stretch(self) -> StillStretch:
        """The samples' still stretch, judged against the forward pass's noise floor as it is now (the floor is
        tracked at stops: :mod:`imu_velocity.floor_tracking`)."""
        self._standing.floor = self.forward.noise_floor
        return self._standing

    @property
    def _stop_block_s(self) -> float:
        """The still stretch's block length (the forward pass's noise floor sets it)."""
        return self._standing_stretch().block_s

    def _standing_for(self) -> float:
        """How long the samples have been one still stretch, not turning (s)."""
        return self._standing.still_span(self.forward.bg, self.forward.turn_tolerance)

    def finish(self) -> SmoothedSegment | None:
        """The end of the data: smooth what is left if it ends standing long enough for the backward
        pass to calibrate; otherwise (it ends moving: steady cruise would pass for standing) that
        segment is the forward pass alone."""
        if self._rows.n == 0:
            return None
        if self._stop is None:
            self._standing_stretch().flush()
        return self._close(ends_at_stop=self._stop is not None
                           or self._standing_for() >= self.config.calibration.duration_s)

    def _close(self, ends_at_stop: bool, upto: int | None = None) -> SmoothedSegment:
        """Smooth the rows before ``upto`` (all of them by default); the rest start the next segment."""
        everything = self._rows.view()
        upto = len(everything) if upto is None else upto
        rows = everything[:upto]
        track, after = self._track.split(upto)
        started_still = self.forward.started_still
        if not self.closed and track.started_still is False:
            rows, track = self._rerun_knowing_the_stop(rows) if ends_at_stop else self._rerun_as_live(rows)
            started_still = track.started_still
        at, q_f, c_f, faulted_f = track.arrays()
        still = (rows[:, _STILL] == 1.0) & (rows[:, _CALIBRATING] != 1.0)
        if ends_at_stop:
            backward = self._backward(rows, at, without_late_ends(still, rows[:, 0], self.forward.late_window_s),
                                      started_still)
        else:
            backward = BackwardPass(np.full_like(q_f, np.nan), np.full_like(c_f, np.nan), False, {},
                                 np.zeros(at.size, dtype=bool))
        fused = combine(q_f, c_f, backward, started_still, faulted_f)
        segment = self._path(rows, at, fused, ends_at_stop, backward.counters)
        self.closed += 1
        self._on_segment(segment)
        self._carry_over(everything[upto:].copy(), after)
        return segment

    def _carry_over(self, rows: np.ndarray, track: SharedTrack) -> None:
        """Start the next segment with the rows (and their shared states) that came after the stop."""
        self._rows = Rows(_ROW)
        self._rows.extend(rows)
        self._track = track
        start_segment(self._seg, float(rows[0, 0]) if len(rows) else np.nan)

    def _rerun_knowing_the_stop(self, rows: np.ndarray) -> tuple[np.ndarray, SharedTrack]:
        """A drive that started moving, run forward once more to its first stop, knowing from the start the
        gyro bias that the stop shows. The first run had to learn the bias while driving, and the tilt it
        gathered meanwhile (a degree a second from a 1 deg/s bias) stays: no car constraint sees a pitch error,
        and it becomes forward acceleration."""
        bias, covariance = self._stop_gyro_bias(rows)
        walk = self.config.noise.gyro_bias_random_walk**2 * float(rows[-1, 0] - rows[0, 0])
        told = (bias, covariance + np.eye(3) * walk)
        return self._rerun(rows, StrapdownEstimator(self.config, smoother_pass=True), told)

    def _rerun_as_live(self, rows: np.ndarray) -> tuple[np.ndarray, SharedTrack]:
        """A drive that started moving and reached no stop (it ends moving, or goes ``smoothing.max_segment_s``
        without one), run forward once more as the live filter runs it (but for the smoother's constraint stds):
        the smoother's passes go without the moving start's level prior because a stop tells them the gyro bias,
        and here nothing does. (Without it, a noisy board switched on while driving reached 44 m/s where the live
        odometry said 8.)"""
        return self._rerun(rows, StrapdownEstimator(self.config))

    def _rerun(self, rows: np.ndarray, estimator: StrapdownEstimator,
               bias: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, SharedTrack]:
        """The segment's samples through ``estimator`` (told the gyro ``bias`` and its covariance once it has
        initialised, if given): its rows and shared states."""
        rows = rows.copy()
        rows[:, 7:] = np.nan
        track = SharedTrack()
        told = bias is None
        for n, row in enumerate(rows):
            e = estimator.update(float(row[0]), row[1:4], row[4:7])
            if not told and estimator.initialised:
                told = True
                estimator.take_gyro_bias(*bias)
            if e is not None:
                estimate_row(e, row[_E:])
                track.add(n, estimator, e)
        return rows, track

    def _stop_gyro_bias(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The gyro bias from the mean rate over the stop that ends ``rows``, and its covariance: what the backward
        pass calibrates on, about every axis. (The vertical's was once the first run's, learnt while driving, in
        case the stop was a steady cruise in a curve; the stop is now one the forward pass agrees it stands at,
        and that bias, sure of itself to a few hundredths of a degree a second and a degree and a half off on
        wid_trial03 from a fifth in, made the two passes disagree by 25 of their standard deviations: combined,
        a speed below both of theirs, -14.5 % against -2.0 % now.)"""
        first, last = self._stop if self._stop is not None else (self._standing.stretch.t0,
                                                                  self._standing.stretch.t1)
        stop = rows[(rows[:, 0] >= first) & (rows[:, 0] <= last)]
        return stop[:, 4:7].mean(axis=0), np.diag(stop[:, 4:7].var(axis=0) / len(stop))

    def _backward(self, rows: np.ndarray, at: np.ndarray, known_still: np.ndarray,
                  forward_started_still: bool) -> BackwardPass:
        """The segment run backwards from its stop. Its mount is aligned at its first pull-away (the approach to the
        stop) only where the forward pass's could be, at a still start: the two are combined."""
        n = len(rows)
        t = rows[:, 0]
        t_back = t[0] + (t[-1] - t[::-1])
        accel, gyro = rows[::-1, 1:4], rows[::-1, 4:7]
        still_back = known_still[::-1]
        # calibrating on the stop at the end of the segment, or not at all (the still stretch grows in
        # whole detector windows, so it needs up to two more to span the calibration time)
        c = self.config
        config = replace(c, initial_speed=0.0, calibration=replace(
            c.calibration, max_wait_s=c.calibration.duration_s + 2.0 * self._stop_block_s),
            nhc=replace(c.nhc, align_mount_yaw=c.nhc.align_mount_yaw and forward_started_still))
        estimator = StrapdownEstimator(config, time_reversed=True, smoother_pass=True)
        at_back = (n - 1 - at)[::-1]  # the shared states' samples in the reversed order, increasing
        shared, covariance = np.empty((at.size, SHARED_SIZE)), np.empty((at.size, SHARED_SIZE, SHARED_SIZE))
        faulted = np.zeros(at.size, dtype=bool)
        # a chunk at a time: the pass's rows of a long segment at 1 kHz are hundreds of megabytes, and only
        # the shared states and their fault flags are wanted
        for a in range(0, n, CHUNK):
            b = min(a + CHUNK, n)
            lo, hi = np.searchsorted(at_back, [a, b])
            out, shared[lo:hi], covariance[lo:hi] = estimator.run(
                t_back[a:b], accel[a:b], -gyro[a:b], still_back[a:b], share_at=at_back[lo:hi] - a)
            faulted[lo:hi] = out[at_back[lo:hi] - a, R_FAULT] == 1.0
        shared, covariance, faulted = shared[::-1], covariance[::-1], faulted[::-1]
        faulted &= np.isfinite(shared[:, 0])
        covariance = weighed(covariance, faulted, in_place=True)
        return BackwardPass(shared, covariance, estimator.started_still, estimator.counters.as_dict(), faulted)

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


def _row(t: float, accel: np.ndarray, gyro: np.ndarray, estimate: Estimate | None) -> np.ndarray:
    """A sample and the forward pass's estimate of it (NaN where it was rejected) as a segment's row."""
    row = np.full(_ROW, np.nan)
    row[0], row[1:4], row[4:7] = t, accel, gyro
    if estimate is not None:
        estimate_row(estimate, row[_E:])
    return row


def smooth_samples(t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, config: EstimatorConfig,
                   progress: Callable[[int], None] | None = None,
                   on_segment: Callable[[SmoothedSegment], None] | None = None) -> StopSmoother:
    """A whole recording through a :class:`StopSmoother` (:meth:`StopSmoother.add_many`), finished: its
    ``segments`` (or what it gave ``on_segment``) are the path."""
    smoother = StopSmoother(config, on_segment)
    smoother.add_many(t, accel, gyro)
    if progress is not None:
        progress(len(t))
    smoother.finish()
    return smoother
