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
from .integration import TriangleArea, cumulative_trapezoid, cumulative_triangles, cumulative_triangles_pchip
from .kalman import ThesisKalmanConfig, filter_axes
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
    'clocked_times',
    'planar_by_integral',
    'planar_kalman_thesis',
    'planar_strapdown',
    'planar_strapdown_smoothed',
    'smoothed_into',
    'strapdown_into',
]

PIECE = 1 << 16
"""samples the forward filter runs, and gives its sink, at a time"""

Integral = Callable[[np.ndarray, np.ndarray], np.ndarray]


def baseline_inputs(series: ImuSeries, calibrate: bool,
                    estimator: EstimatorConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Accel and gyro with the still-start offsets removed (when the recording starts still)."""
    estimator = estimator or EstimatorConfig()
    if not calibrate:
        return series.accel, series.gyro
    still = find_still_start(series.t, series.accel, series.gyro, estimator.calibration.duration_s,
                             estimator.still)
    if still is None:
        return series.accel, series.gyro
    return still_calibration(series.accel[still], series.gyro[still]).apply(series.accel, series.gyro)


def planar_by_integral(method: str, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                       integral: Integral, initial_speed: float = 0.0) -> PlanarPath:
    """Heading = ∫gz, ground accel = R(heading)·(ax, ay), velocity = ∫accel, position = ∫velocity."""
    tr = t - t[0]
    heading = integral(tr, gyro[:, 2])
    a_ground = rotate_planar(heading, accel[:, 0:2])
    velocity = integral(tr, a_ground) + np.array([initial_speed, 0.0])
    xy = integral(tr, velocity)
    return PlanarPath(method, t, xy, velocity, heading, accel_filtered=a_ground)


def planar_kalman_thesis(t: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                         config: ThesisKalmanConfig, initial_speed: float = 0.0) -> PlanarPath:
    """The thesis filter per ground axis: its [a, v, p] states give the path directly."""
    tr = t - t[0]
    heading = cumulative_trapezoid(tr, gyro[:, 2])
    a_ground = rotate_planar(heading, accel[:, 0:2])
    states = filter_axes(tr, a_ground, config)
    velocity = states[:, :, 1] + np.array([initial_speed, 0.0])
    xy = states[:, :, 2] + np.outer(tr, [initial_speed, 0.0])
    return PlanarPath('kalman_thesis', t, xy, velocity, heading, accel_filtered=states[:, :, 0],
                      extras={'accel_ground_raw': a_ground})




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


BASELINE_METHODS: dict[str, Callable[[CompareConfig], Integral]] = {
    'trapezoidal': lambda cfg: cumulative_trapezoid,
    'triangles': lambda cfg: (lambda x, y: cumulative_triangles(x, y, cfg.triangle_points,
                                                                TriangleArea(cfg.triangle_area))),
    'triangles_pchip': lambda cfg: (lambda x, y: cumulative_triangles_pchip(x, y, cfg.triangle_points)),
}
