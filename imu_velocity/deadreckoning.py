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
from .smoothing import smooth_samples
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
]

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
    estimator = StrapdownEstimator(config)
    t = clocked_times(series, config) if times is None else times
    rows = estimator.run(t, series.accel, series.gyro)
    if progress is not None:
        progress(t.size)
    rows = rows[np.isfinite(rows[:, R_T])]
    if not len(rows):
        raise ValueError(f'{series.source or "recording"}: the filter accepted none of its samples')
    path = PlanarPath('kalman_forward', rows[:, R_T], rows[:, R_P:R_P + 2], rows[:, R_VW:R_VW + 2], rows[:, R_HEADING],
                      accel_filtered=rows[:, R_ACCEL:R_ACCEL + 3], extras={'still': rows[:, R_STILL] == 1.0})
    counters = estimator.counters.as_dict()
    counters['mount_yaw_deg'] = float(np.degrees(estimator.mount_yaw))
    counters['lever_arm_m'] = float(estimator.lever)
    return path, counters


def planar_strapdown_smoothed(series: ImuSeries, config: EstimatorConfig,
                              progress: Callable[[int], None] | None = None,
                              times: np.ndarray | None = None) -> tuple[PlanarPath, dict[str, float]]:
    """The filter smoothed stop by stop (:mod:`imu_velocity.smoothing`, offline, IMU only): method ``kalman``.
    ``times``: :func:`clocked_times` of the series, when already known."""
    t = clocked_times(series, config) if times is None else times
    smoother = smooth_samples(t, series.accel, series.gyro, config, progress)
    segments = smoother.segments
    if not segments:
        raise ValueError(f'{series.source or "recording"}: no samples to smooth')
    t = np.concatenate([s.t for s in segments])
    path = PlanarPath('kalman', t, np.concatenate([s.xy for s in segments]),
                      np.concatenate([s.velocity for s in segments]), np.concatenate([s.heading for s in segments]),
                      accel_filtered=np.concatenate([s.accel for s in segments]),
                      extras={'still': np.concatenate([s.still for s in segments])})
    counters = smoother.forward.counters.as_dict()
    counters['segments'] = len(segments)
    for segment in segments:
        for name, value in segment.counters.items():
            counters[f'backward_{name}'] = counters.get(f'backward_{name}', 0) + value
    return path, counters


BASELINE_METHODS: dict[str, Callable[[CompareConfig], Integral]] = {
    'trapezoidal': lambda cfg: cumulative_trapezoid,
    'triangles': lambda cfg: (lambda x, y: cumulative_triangles(x, y, cfg.triangle_points,
                                                                TriangleArea(cfg.triangle_area))),
    'triangles_pchip': lambda cfg: (lambda x, y: cumulative_triangles_pchip(x, y, cfg.triangle_points)),
}
