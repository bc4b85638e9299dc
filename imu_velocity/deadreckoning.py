"""Planar dead reckoning (brief, Table 2) by each integration method.

Heading comes from the z gyro, body accelerations are rotated into the ground
plane and integrated twice. ``strapdown`` runs the EKF sample by sample, the
same code the estimator node runs.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from .calibration import find_still_start, still_calibration
from .config import CompareConfig, EstimatorConfig
from .integration import TriangleArea, cumulative_trapezoid, cumulative_triangles, cumulative_triangles_pchip
from .kalman import ThesisKalmanConfig, filter_axes
from .rotation import rotate_planar
from .strapdown import StrapdownEstimator
from .types import ImuSeries, PlanarPath

__all__ = [
    'BASELINE_METHODS',
    'baseline_inputs',
    'planar_by_integral',
    'planar_kalman_thesis',
    'planar_strapdown',
    'planar_strapdown_smoothed',
]

Integral = Callable[[np.ndarray, np.ndarray], np.ndarray]
_SHARED_POINTS = 60000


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




@dataclass
class _Run:
    """One estimator pass, sample by sample; rows of rejected samples stay NaN."""

    t: np.ndarray
    xy: np.ndarray
    velocity_world: np.ndarray
    velocity_body: np.ndarray
    heading: np.ndarray
    accel: np.ndarray
    still: np.ndarray
    calibrating: np.ndarray
    counters: dict[str, float]
    started_still: bool
    shared: np.ndarray | None = None
    shared_covariance: np.ndarray | None = None

    @property
    def kept(self) -> np.ndarray:
        return np.isfinite(self.t)


def _run_estimator(t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, config: EstimatorConfig,
                   progress: Callable[[int], None] | None = None, shared_at: np.ndarray | None = None,
                   known_still: np.ndarray | None = None) -> _Run:
    """``shared_at``: the sample indices (ascending) to record the smoother's shared state at."""
    estimator = StrapdownEstimator(config)
    n = t.size
    run = _Run(np.full(n, np.nan), np.full((n, 2), np.nan), np.full((n, 2), np.nan), np.full((n, 2), np.nan),
               np.full(n, np.nan), np.full((n, 3), np.nan), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool), {},
               False)
    m = StrapdownEstimator.SHARED_SIZE
    slot = np.full(n, -1)
    if shared_at is not None:
        slot[shared_at] = np.arange(shared_at.size)
        run.shared = np.full((shared_at.size, m), np.nan)
        run.shared_covariance = np.full((shared_at.size, m, m), np.nan)
    for i in range(n):
        e = estimator.update(float(t[i]), accel[i], gyro[i], known_still is not None and bool(known_still[i]))
        if progress is not None and i % 2000 == 0:
            progress(i)
        if e is None:
            continue
        if slot[i] >= 0 and not e.calibrating:
            run.shared[slot[i]], run.shared_covariance[slot[i]] = estimator.shared_state()
        run.t[i] = e.t
        run.xy[i] = e.position[:2]
        run.velocity_world[i] = e.velocity_world[:2]
        run.velocity_body[i] = e.velocity_body[:2]
        run.heading[i] = e.heading
        run.accel[i] = e.accel_body
        run.still[i] = e.still
        run.calibrating[i] = e.calibrating
    run.counters = estimator.counters.as_dict()
    run.counters['mount_yaw_deg'] = float(np.degrees(estimator.mount_yaw))
    run.started_still = estimator.started_still
    return run


def planar_strapdown(series: ImuSeries, config: EstimatorConfig,
                     progress: Callable[[int], None] | None = None) -> tuple[PlanarPath, dict[str, float]]:
    """The estimator node's filter, run over a recording: method ``kalman``."""
    run = _run_estimator(series.t, series.accel, series.gyro, config, progress)
    k = run.kept
    path = PlanarPath('kalman', run.t[k], run.xy[k], run.velocity_world[k], run.heading[k],
                      accel_filtered=run.accel[k], extras={'still': run.still[k]})
    return path, run.counters


def planar_strapdown_smoothed(series: ImuSeries, config: EstimatorConfig,
                              progress: Callable[[int], None] | None = None
                              ) -> tuple[PlanarPath, dict[str, float]]:
    """Two-filter smoother (offline, IMU only): method ``kalman_smoothed``.

    The same filter (with the constraint stds of ``config.smoothing``) runs
    forward and over the time-reversed recording (time and rates negated,
    specific force unchanged, so the vehicle drives backwards from its final
    stop). At each sample the two passes' estimates of what they share
    (vehicle-frame velocity, tilt, biases: :meth:`StrapdownEstimator.shared_state`),
    each built from the samples on its side only, are combined by their
    covariances; heading is the forward pass's, and the path is the integral
    of the combined velocity.
    """
    config = copy.deepcopy(config)
    config.nhc.lateral_sigma = config.smoothing.nhc_lateral_sigma
    config.nhc.vertical_sigma = config.smoothing.nhc_vertical_sigma
    n = series.t.size
    # the shared state is 11 numbers and their covariance: kept at most every ``stride`` samples,
    # so a long 1 kHz recording does not need gigabytes; the correction is interpolated between
    stride = max(1, -(-n // _SHARED_POINTS))
    at = np.unique(np.concatenate([np.arange(0, n, stride), [n - 1]]))
    forward = _run_estimator(series.t, series.accel, series.gyro, config, progress, shared_at=at)
    t_back = series.t[0] + (series.t[-1] - series.t[::-1])
    # the end speed is not known: the backward pass starts from its own still calibration, if any;
    # where the forward pass found the vehicle standing, so does the backward one (a pass that
    # arrives at a stop with a tilt error would not see it from its own gravity-free acceleration)
    known_still = _without_late_ends(forward.still & ~forward.calibrating, series.t, config.still.window_s)
    backward = _run_estimator(t_back, series.accel[::-1], -series.gyro[::-1], replace(config, initial_speed=0.0),
                              shared_at=(n - 1 - at)[::-1], known_still=known_still[::-1])
    fused = _combine(forward, backward)
    k = forward.kept & backward.kept[::-1]
    known = np.isfinite(fused[:, 0]) & k[at]
    correction = fused[known] - np.nan_to_num(forward.velocity_body[at][known])
    t = series.t[k]
    vel = np.nan_to_num(forward.velocity_body[k])
    if known.any():  # a recording shorter than the still-start calibration has nothing to combine
        vel = vel + np.stack([np.interp(t, series.t[at][known], correction[:, j]) for j in range(2)], axis=1)
    heading = forward.heading[k]
    world = rotate_planar(heading, vel)
    xy = cumulative_trapezoid(t - t[0], world)
    path = PlanarPath('kalman_smoothed', t, xy, world, heading, accel_filtered=forward.accel[k],
                      extras={'still': forward.still[k]})
    counters = dict(forward.counters)
    counters.update({f'backward_{name}': value for name, value in backward.counters.items()})
    return path, counters


def _combine(forward: _Run, backward: _Run) -> np.ndarray:
    """Vehicle-frame (forward, lateral) velocity at the shared-state instants: the two passes'
    shared states combined by their covariances (NaN where neither pass has one)."""
    flip = StrapdownEstimator.SHARED_TIME_REVERSAL
    q_b = backward.shared[::-1] * flip
    c_b = backward.shared_covariance[::-1] * np.outer(flip, flip)
    q_f, c_f = forward.shared, forward.shared_covariance
    fused = np.full((q_f.shape[0], 2), np.nan)
    both = np.isfinite(q_f[:, 0]) & np.isfinite(q_b[:, 0])
    eye = np.eye(q_f.shape[1]) * 1e-12
    info_f, info_b = np.linalg.inv(c_f[both] + eye), np.linalg.inv(c_b[both] + eye)
    combined = np.linalg.solve(info_f + info_b, info_f @ q_f[both][:, :, None] + info_b @ q_b[both][:, :, None])
    fused[both] = combined[:, 0:2, 0]
    # where one pass is still calibrating it knows the vehicle stands (if its start was still);
    # otherwise the other pass is all there is
    only_f = ~both & np.isfinite(q_f[:, 0])
    only_b = ~both & np.isfinite(q_b[:, 0])
    fused[only_f] = 0.0 if backward.started_still else q_f[only_f, 0:2]
    fused[only_b] = 0.0 if forward.started_still else q_b[only_b, 0:2]
    return fused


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


BASELINE_METHODS: dict[str, Callable[[CompareConfig], Integral]] = {
    'trapezoidal': lambda cfg: cumulative_trapezoid,
    'triangles': lambda cfg: (lambda x, y: cumulative_triangles(x, y, cfg.triangle_points,
                                                                TriangleArea(cfg.triangle_area))),
    'triangles_pchip': lambda cfg: (lambda x, y: cumulative_triangles_pchip(x, y, cfg.triangle_points)),
}
