"""Planar dead reckoning (brief, Table 2) by each integration method.

Heading comes from the z gyro, body accelerations are rotated into the ground
plane and integrated twice. ``strapdown`` runs the EKF sample by sample, the
same code the estimator node runs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .calibration import find_still_start, still_calibration
from .config import CompareConfig, EstimatorConfig
from .integration import RunningIntegral, RunningTrapezoid, RunningTriangles, RunningTrianglesPchip, TriangleArea
from .kalman import RunningThesisKalman, ThesisKalmanConfig
from .rotation import rotate_planar
from .sample_clock import sample_times
from .path_score import PathSink
from .smoothing import SmoothedSegment, smooth_samples
from .filter_core import R_ACCEL, R_HEADING, R_P, R_STILL, R_T, R_VW
from .strapdown import StrapdownEstimator
from .types import ImuSeries, PlanarPath

__all__ = [
    'BASELINE_METHODS',
    'baseline_inputs',
    'baseline_offsets',
    'clocked_times',
    'integral_into',
    'planar_by_integral',
    'planar_kalman_thesis',
    'planar_strapdown',
    'planar_strapdown_smoothed',
    'smoothed_into',
    'strapdown_into',
    'thesis_into',
]

PIECE = 1 << 14
"""samples the forward filter runs, and gives its sink, at a time"""
BASELINE_PIECE = 1 << 13
"""samples the baselines integrate at a time (the triangles' sub-points are a dozen doubles a sample per axis)"""

def baseline_offsets(series: ImuSeries, calibrate: bool,
                     estimator: EstimatorConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The still-start offsets (accel, gyro) the baselines take off (zero when not calibrating, or when the
    recording does not start still)."""
    estimator = estimator or EstimatorConfig()
    still = find_still_start(series.t, series.accel, series.gyro, estimator.calibration.duration_s,
                             estimator.still) if calibrate else None
    if still is None:
        return np.zeros(3), np.zeros(3)
    calibration = still_calibration(series.accel[still], series.gyro[still])
    return calibration.accel_offset, calibration.gyro_bias


def baseline_inputs(series: ImuSeries, calibrate: bool,
                    estimator: EstimatorConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Accel and gyro with the still-start offsets removed (when the recording starts still)."""
    accel_offset, gyro_bias = baseline_offsets(series, calibrate, estimator)
    return series.accel - accel_offset, series.gyro - gyro_bias


def planar_by_integral(method: str, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                       integral: Callable[[], RunningIntegral], initial_speed: float = 0.0) -> PlanarPath:
    """Heading = ∫gz, ground accel = R(heading)·(ax, ay), velocity = ∫accel, position = ∫velocity
    (:func:`integral_into`; ``integral``: a fresh running integral, ``BASELINE_METHODS``)."""
    sink = PathSink(method)
    integral_into(sink, t, accel, gyro, integral, initial_speed)
    return sink.finish()[0]


NO_OFFSETS = (np.zeros(3), np.zeros(3))


def integral_into(sink: PathSink, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                  integral: Callable[[], RunningIntegral], initial_speed: float = 0.0,
                  offsets: tuple[np.ndarray, np.ndarray] = NO_OFFSETS) -> None:
    """:func:`planar_by_integral`'s path into ``sink`` (``offsets``: accel and gyro offsets taken off first),
    :data:`BASELINE_PIECE` samples at a time: each of the three integrals passes what it settles on to the next, and
    the samples all three have settled go to the sink."""
    _PlanarChain(sink, t, accel, gyro, integral, initial_speed, offsets).run()


class _PlanarChain:
    """Heading → ground acceleration → velocity → position through three running integrals, a block at a time."""

    def __init__(self, sink: PathSink, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                 integral: Callable[[], RunningIntegral], initial_speed: float,
                 offsets: tuple[np.ndarray, np.ndarray]) -> None:
        self.sink, self.t, self.accel, self.gyro, self.offsets = sink, t, accel, gyro, offsets
        self.start_velocity = np.array([initial_speed, 0.0])
        self.heading_of, self.velocity_of, self.position_of = integral(), integral(), integral()
        self.settled = {'heading': 0, 'velocity': 0, 'position': 0}
        self.waiting = {'heading': np.zeros(0), 'accel': np.zeros((0, 2)), 'velocity': np.zeros((0, 2))}
        """the values of the samples from the first one without a position"""

    def run(self) -> None:
        for a in range(0, self.t.size, BASELINE_PIECE):
            b = min(a + BASELINE_PIECE, self.t.size)
            self._headings(self.heading_of.feed(self._since_start(a, b), self.gyro[a:b, 2] - self.offsets[1][2]))
        self._headings(self.heading_of.finish())
        self._velocities(self.velocity_of.finish())
        self._positions(self.position_of.finish())

    def _since_start(self, a: int, b: int) -> np.ndarray:
        return self.t[a:b] - self.t[0]

    def _settled(self, stage: str, count: int) -> tuple[int, int]:
        """The samples a stage has just settled ``count`` more of."""
        a = self.settled[stage]
        self.settled[stage] = a + count
        return a, a + count

    def _wait(self, name: str, values: np.ndarray) -> None:
        self.waiting[name] = np.concatenate([self.waiting[name], values])

    def _headings(self, heading: np.ndarray) -> None:
        a, b = self._settled('heading', heading.shape[0])
        ground = rotate_planar(heading, self.accel[a:b, 0:2] - self.offsets[0][0:2])
        self._wait('heading', heading)
        self._wait('accel', ground)
        self._velocities(self.velocity_of.feed(self._since_start(a, b), ground))

    def _velocities(self, velocity: np.ndarray) -> None:
        velocity = velocity + self.start_velocity
        a, b = self._settled('velocity', velocity.shape[0])
        self._wait('velocity', velocity)
        self._positions(self.position_of.feed(self._since_start(a, b), velocity))

    def _positions(self, xy: np.ndarray) -> None:
        k = xy.shape[0]
        a, b = self._settled('position', k)
        heading, accel, velocity = (self.waiting[name][:k] for name in ('heading', 'accel', 'velocity'))
        self.waiting = {name: values[k:] for name, values in self.waiting.items()}
        self.sink.add(PlanarPath(self.sink.method, self.t[a:b], xy, velocity, heading, accel_filtered=accel))


def planar_kalman_thesis(t: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                         config: ThesisKalmanConfig, initial_speed: float = 0.0) -> PlanarPath:
    """The thesis filter per ground axis: its [a, v, p] states give the path directly (:func:`thesis_into`)."""
    sink = PathSink('kalman_thesis')
    thesis_into(sink, t, accel, gyro, config, initial_speed)
    return sink.finish()[0]


def thesis_into(sink: PathSink, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, config: ThesisKalmanConfig,
                initial_speed: float = 0.0, offsets: tuple[np.ndarray, np.ndarray] = NO_OFFSETS) -> None:
    """:func:`planar_kalman_thesis`'s path into ``sink``, :data:`BASELINE_PIECE` samples at a time."""
    heading_of, axes = RunningTrapezoid(), RunningThesisKalman(config)
    start = np.array([initial_speed, 0.0])
    for a in range(0, t.size, BASELINE_PIECE):
        b = a + BASELINE_PIECE
        tr = t[a:b] - t[0]
        heading = heading_of.feed(tr, gyro[a:b, 2] - offsets[1][2])
        ground = rotate_planar(heading, accel[a:b, 0:2] - offsets[0][0:2])
        states = axes.feed(tr, ground)
        sink.add(PlanarPath('kalman_thesis', t[a:b], states[:, :, 2] + np.outer(tr, start),
                            states[:, :, 1] + start, heading, accel_filtered=states[:, :, 0],
                            extras={'accel_ground_raw': ground}))


def clocked_times(series: ImuSeries, config: EstimatorConfig) -> np.ndarray:
    """The recording's stamps through the sample clock, as the estimator node takes them one by one."""
    return sample_times(series.t, config.clock, config.max_dt)


def planar_strapdown(series: ImuSeries, config: EstimatorConfig,
                     progress: Callable[[int], None] | None = None,
                     times: np.ndarray | None = None) -> tuple[PlanarPath, dict[str, float]]:
    """The estimator node's filter, run over a recording as it runs live (:meth:`StrapdownEstimator.run`, the
    same path compiled): method ``kalman_forward``. Rejected samples are left out. ``times``:
    :func:`clocked_times` of the series, when already known."""
    sink = PathSink('kalman_forward')
    counters = strapdown_into(sink, series, config, progress, times)
    return sink.finish()[0], counters


def strapdown_into(sink: PathSink, series: ImuSeries, config: EstimatorConfig,
                   progress: Callable[[int], None] | None = None, times: np.ndarray | None = None) -> dict[str, float]:
    """:func:`planar_strapdown`'s path into ``sink``, :data:`PIECE` samples at a time (the filter's rows of an
    hour at 1 kHz are half a gigabyte); returns the filter's counters."""
    estimator = StrapdownEstimator(config)
    t = clocked_times(series, config) if times is None else times
    for a in range(0, t.size, PIECE):
        rows = estimator.run(t[a:a + PIECE], series.accel[a:a + PIECE], series.gyro[a:a + PIECE])
        rows = rows[np.isfinite(rows[:, R_T])]
        sink.add(PlanarPath(sink.method, rows[:, R_T], rows[:, R_P:R_P + 2], rows[:, R_VW:R_VW + 2],
                            rows[:, R_HEADING], accel_filtered=rows[:, R_ACCEL:R_ACCEL + 3],
                            extras={'still': rows[:, R_STILL] == 1.0}))
        if progress is not None:
            progress(min(a + PIECE, t.size))
    if sink.empty:
        raise ValueError(f'{series.source or "recording"}: the filter accepted none of its samples')
    counters = estimator.counters.as_dict()
    counters['mount_yaw_deg'] = float(np.degrees(estimator.mount_yaw))
    counters['lever_arm_m'] = float(estimator.lever)
    return counters


def planar_strapdown_smoothed(series: ImuSeries, config: EstimatorConfig,
                              progress: Callable[[int], None] | None = None,
                              times: np.ndarray | None = None) -> tuple[PlanarPath, dict[str, float]]:
    """The filter smoothed stop by stop (:mod:`imu_velocity.smoothing`, offline, IMU only): method ``kalman``.
    ``times``: :func:`clocked_times` of the series, when already known."""
    sink = PathSink('kalman')
    counters = smoothed_into(sink, series, config, progress, times)
    return sink.finish()[0], counters


def smoothed_into(sink: PathSink, series: ImuSeries, config: EstimatorConfig,
                  progress: Callable[[int], None] | None = None, times: np.ndarray | None = None) -> dict[str, float]:
    """:func:`planar_strapdown_smoothed`'s path into ``sink``, a segment at a time as each closes; returns the
    counters (the forward pass's, and the backward passes' summed)."""
    t = clocked_times(series, config) if times is None else times
    counters: dict[str, float] = {'segments': 0}

    def take(segment: SmoothedSegment) -> None:
        counters['segments'] += 1
        for name, value in segment.counters.items():
            counters[f'backward_{name}'] = counters.get(f'backward_{name}', 0) + value
        sink.add(PlanarPath(sink.method, segment.t, segment.xy, segment.velocity, segment.heading,
                            accel_filtered=segment.accel, extras={'still': segment.still}))

    smoother = smooth_samples(t, series.accel, series.gyro, config, progress, on_segment=take)
    if sink.empty:
        raise ValueError(f'{series.source or "recording"}: no samples to smooth')
    return {**smoother.forward.counters.as_dict(), **counters}


BASELINE_METHODS: dict[str, Callable[[CompareConfig], Callable[[], RunningIntegral]]] = {
    'trapezoidal': lambda cfg: RunningTrapezoid,
    'triangles': lambda cfg: (lambda: RunningTriangles(cfg.triangle_points, TriangleArea(cfg.triangle_area))),
    'triangles_pchip': lambda cfg: (lambda: RunningTrianglesPchip(cfg.triangle_points)),
}
"""each baseline's running integral (a fresh one per call), by its compare settings"""
