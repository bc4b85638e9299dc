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
from .strapdown import StrapdownEstimator
from .types import ImuSeries, PlanarPath

__all__ = [
    'BASELINE_METHODS',
    'baseline_inputs',
    'planar_by_integral',
    'planar_kalman_thesis',
    'planar_strapdown',
]

Integral = Callable[[np.ndarray, np.ndarray], np.ndarray]


def baseline_inputs(series: ImuSeries, calibrate: bool,
                    estimator: EstimatorConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Accel and gyro with the still-start offsets removed (when the recording starts still)."""
    estimator = estimator or EstimatorConfig()
    if not calibrate:
        return series.accel, series.gyro
    still = find_still_start(series.t, series.accel, series.gyro, estimator.calibration.duration_s,
                             estimator.still.accel_std, estimator.still.gyro_rate)
    if still is None:
        return series.accel, series.gyro
    return still_calibration(series.accel[still], series.gyro[still]).apply(series.accel, series.gyro)


def _ground_plane(heading: np.ndarray, accel: np.ndarray) -> np.ndarray:
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * accel[:, 0] - s * accel[:, 1], s * accel[:, 0] + c * accel[:, 1]], axis=1)


def planar_by_integral(method: str, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                       integral: Integral, initial_speed: float = 0.0) -> PlanarPath:
    """Heading = ∫gz, ground accel = R(heading)·(ax, ay), velocity = ∫accel, position = ∫velocity."""
    tr = t - t[0]
    heading = integral(tr, gyro[:, 2])
    a_ground = _ground_plane(heading, accel)
    velocity = integral(tr, a_ground) + np.array([initial_speed, 0.0])
    xy = integral(tr, velocity)
    return PlanarPath(method, t, xy, velocity, heading, accel_filtered=a_ground)


def planar_kalman_thesis(t: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                         config: ThesisKalmanConfig, initial_speed: float = 0.0) -> PlanarPath:
    """The thesis filter per ground axis: its [a, v, p] states give the path directly."""
    tr = t - t[0]
    heading = cumulative_trapezoid(tr, gyro[:, 2])
    a_ground = _ground_plane(heading, accel)
    states = filter_axes(tr, a_ground, config)
    velocity = states[:, :, 1] + np.array([initial_speed, 0.0])
    xy = states[:, :, 2] + np.outer(tr, [initial_speed, 0.0])
    return PlanarPath('kalman_thesis', t, xy, velocity, heading, accel_filtered=states[:, :, 0],
                      extras={'accel_ground_raw': a_ground})




def planar_strapdown(series: ImuSeries, config: EstimatorConfig,
                     progress: Callable[[int], None] | None = None) -> tuple[PlanarPath, dict[str, int]]:
    estimator = StrapdownEstimator(config)
    n = len(series)
    t = np.empty(n)
    xy = np.empty((n, 2))
    vel = np.empty((n, 2))
    heading = np.empty(n)
    accel = np.empty((n, 3))
    still = np.zeros(n, dtype=bool)
    k = 0
    for i in range(n):
        e = estimator.update(float(series.t[i]), series.accel[i], series.gyro[i])
        if progress is not None and i % 2000 == 0:
            progress(i)
        if e is None:
            continue
        t[k] = e.t
        xy[k] = e.position[:2]
        vel[k] = e.velocity_world[:2]
        heading[k] = e.heading
        accel[k] = e.accel_body
        still[k] = e.still
        k += 1
    path = PlanarPath('kalman', t[:k], xy[:k], vel[:k], heading[:k], accel_filtered=accel[:k],
                      extras={'still': still[:k]})
    counters = estimator.counters.as_dict()
    counters['mount_yaw_deg'] = float(np.degrees(estimator.mount_yaw))
    return path, counters


BASELINE_METHODS: dict[str, Callable[[CompareConfig], Integral]] = {
    'trapezoidal': lambda cfg: cumulative_trapezoid,
    'triangles': lambda cfg: (lambda x, y: cumulative_triangles(x, y, cfg.triangle_points,
                                                                TriangleArea(cfg.triangle_area))),
    'triangles_pchip': lambda cfg: (lambda x, y: cumulative_triangles_pchip(x, y, cfg.triangle_points)),
}
