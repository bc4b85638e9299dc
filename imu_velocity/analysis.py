"""Runs every integration method on a recording and scores it against ground truth.

ROS-free: takes an :class:`ImuSeries` (and :class:`GroundTruth`), returns
plain results that ``report`` writes out and the comparison node publishes.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from .config import CompareConfig, EstimatorConfig
from .deadreckoning import (BASELINE_METHODS, baseline_inputs, clocked_times, planar_by_integral,
                            planar_kalman_thesis, planar_strapdown, planar_strapdown_smoothed)
from .kalman import ThesisKalmanConfig
from .rotation import rotate_planar
from .types import GroundTruth, ImuSeries, PlanarPath

__all__ = ['BagResult', 'MethodScore', 'add_path', 'align_to_truth', 'compare_recording', 'score_path',
           'speed_rms_error']

METHOD_ORDER = ('trapezoidal', 'triangles', 'triangles_pchip', 'kalman_thesis', 'kalman_forward', 'kalman')
ESTIMATOR_METHODS = ('kalman_forward', 'kalman')


@dataclass
class MethodScore:
    distance_m: float
    end_xy: list[float]
    final_speed_mps: float
    distance_error_pct: float | None
    end_error_m: float | None
    path_rmse_m: float | None

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class BagResult:
    bag: str
    series: ImuSeries
    truth: GroundTruth | None
    paths: dict[str, PlanarPath]
    scores: dict[str, MethodScore]
    counters: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict:
        truth = None
        if self.truth is not None:
            end = self.truth.end_xy
            truth = {'distance_m': _finite(self.truth.distance),
                     'end_xy': [float(end[0]), float(end[1])] if end is not None else None}
        return {'bag': self.bag, 'samples': len(self.series), 'duration_s': float(self.series.duration),
                'skipped': list(self.series.skipped),
                'truth': truth, 'methods': {name: s.as_dict() for name, s in self.scores.items()}}


def _finite(value: float | None) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return float(value)


def _heading_after(xy: np.ndarray, distance: float) -> float | None:
    steps = np.hypot(*np.diff(xy, axis=0).T)
    travelled = np.concatenate([[0.0], np.cumsum(steps)])
    k = int(np.searchsorted(travelled, distance))
    if k >= len(xy) or distance <= 0:
        return None
    d = xy[k] - xy[0]
    return math.atan2(d[1], d[0])


def align_to_truth(xy: np.ndarray, truth: GroundTruth, distance: float) -> np.ndarray:
    """Rotate a path about its start so its direction after ``distance`` metres matches the truth's.

    IMU-only odometry has no absolute heading: its odom frame starts at yaw 0.
    The truth is in ENU. One rigid rotation, fixed by the first metres of
    travel, puts both in one frame; nothing later is fitted.
    """
    if not truth.has_path:
        return xy
    start = xy[0]
    truth_xy = truth.xy - truth.xy[0]
    h_truth = _heading_after(truth_xy, distance)
    h_path = _heading_after(xy - start, distance)
    if h_truth is None or h_path is None:
        return xy - start
    return rotate_planar(h_truth - h_path, xy - start)


def score_path(path: PlanarPath, truth: GroundTruth | None, align_distance: float) -> tuple[MethodScore, np.ndarray]:
    xy = path.xy - path.xy[0]
    distance = path.distance
    speed = path.speed
    final_speed = float(speed[-1]) if speed.size else 0.0
    if truth is None:
        return MethodScore(distance, [float(xy[-1, 0]), float(xy[-1, 1])], final_speed, None, None, None), xy
    truth_distance = truth.distance
    err_pct = 100.0 * (distance - truth_distance) / truth_distance if truth_distance > 0 else None
    end_error = rmse = None
    if truth.has_path:
        xy = align_to_truth(xy, truth, align_distance)
        truth_xy = truth.xy - truth.xy[0]
        end_error = float(np.hypot(*(xy[-1] - truth_xy[-1])))
        inside = (truth.t >= path.t[0]) & (truth.t <= path.t[-1])
        if inside.any():
            ex = np.interp(truth.t[inside], path.t, xy[:, 0])
            ey = np.interp(truth.t[inside], path.t, xy[:, 1])
            rmse = float(np.sqrt(np.mean((ex - truth_xy[inside, 0]) ** 2 + (ey - truth_xy[inside, 1]) ** 2)))
    return MethodScore(float(distance), [float(xy[-1, 0]), float(xy[-1, 1])], final_speed, _finite(err_pct),
                       _finite(end_error), _finite(rmse)), xy


def speed_rms_error(path: PlanarPath, truth: GroundTruth) -> float:
    """RMS of the path's speed against the truth's, at the truth's stamps, m/s: unlike a distance, errors of
    either sign do not cancel."""
    if truth.speed is None:
        raise ValueError('the ground truth has no speed to compare with')
    return float(np.sqrt(np.mean((np.interp(truth.t, path.t, path.speed) - truth.speed) ** 2)))


def _with_gaps_said(series: ImuSeries, max_dt: float) -> ImuSeries:
    """The series, its stamp gaps longer than ``max_dt`` said in ``skipped`` (samples the recording lacks:
    every filter carries on across a gap, the Kalman ones with widened doubt)."""
    steps = np.diff(series.t)
    gaps = np.flatnonzero(steps > max_dt)
    if not gaps.size:
        return series
    longest = int(gaps[np.argmax(steps[gaps])])
    note = (f'{gaps.size} gap(s) in the stamps longer than {max_dt:g} s (the longest {steps[longest]:.3g} s, '
            f'{series.t[longest] - series.t[0]:.1f} s in)')
    return replace(series, skipped=series.skipped + (note,))


def compare_recording(name: str, series: ImuSeries, truth: GroundTruth | None, config: CompareConfig,
                      estimator: EstimatorConfig, progress: Callable[[str, float], None] | None = None,
                      methods: tuple[str, ...] = METHOD_ORDER, threads: int = 1) -> BagResult:
    """Every method on one recording: 2-D path, velocity, distance, scores. Samples no IMU gives are
    left out and said in the series' ``skipped`` (:meth:`ImuSeries.usable`); bad stamps or fewer than
    three usable samples raise an ImuVelocityError naming the recording. With ``threads`` > 1 the
    baselines and the forward filter (``kalman_forward``) run in a thread beside the smoother (``kalman``);
    the results are the same either way."""
    series = _with_gaps_said(series.usable(min_samples=3), estimator.max_dt)
    report = progress or (lambda _m, _f: None)
    unknown = [m for m in methods if m not in METHOD_ORDER]
    if unknown:
        raise ValueError(f'unknown method {unknown[0]!r}; known: {", ".join(METHOD_ORDER)}')
    methods = tuple(m for m in methods if m != 'kalman_forward' or config.forward)
    filters = [m for m in methods if m in ESTIMATOR_METHODS]
    cfg = _with_ranges(estimator, series) if series.accel_range and not estimator.noise.accel_range else estimator
    times = clocked_times(series, cfg) if filters else None  # the stamps through the sample clock, once for both
    paths: dict[str, PlanarPath] = {}
    counters_of: dict[str, dict[str, float]] = {}

    def baselines() -> None:
        others = [m for m in methods if m not in ESTIMATOR_METHODS]
        accel, gyro = baseline_inputs(series, config.baseline_calibration, estimator) if others else (None, None)
        for method in others:
            report(method, 0.0)
            if method == 'kalman_thesis':
                paths[method] = planar_kalman_thesis(series.t, accel, gyro, ThesisKalmanConfig(
                    thesis_noise=config.thesis_noise, seed=config.seed), estimator.initial_speed)
            else:
                paths[method] = planar_by_integral(method, series.t, accel, gyro, BASELINE_METHODS[method](config),
                                                   estimator.initial_speed)
            report(method, 1.0)

    def strapdown(method: str) -> None:
        paths[method], counters_of[method] = _strapdown_path(method, series, cfg, times, report)

    def the_rest() -> None:
        baselines()
        for method in filters:
            if method != 'kalman':
                strapdown(method)

    if threads > 1 and 'kalman' in filters:
        # the smoother here, the rest beside it (the compiled loops let go of the GIL)
        with ThreadPoolExecutor(1) as beside:
            rest = beside.submit(the_rest)
            strapdown('kalman')
            rest.result()
    else:
        the_rest()
        if 'kalman' in filters:
            strapdown('kalman')
    counters = {k: v for m in filters for k, v in _named(m, counters_of[m]).items()}
    result = BagResult(name, series, truth, {}, {}, counters)
    for method in methods:
        add_path(result, paths[method], config.align_distance_m)
    return result


def _strapdown_path(method: str, series: ImuSeries, cfg: EstimatorConfig, times: np.ndarray,
                    report: Callable[[str, float], None]) -> tuple[PlanarPath, dict[str, float]]:
    report(method, 0.0)
    n = max(len(series), 1)
    run = planar_strapdown_smoothed if method == 'kalman' else planar_strapdown
    out = run(series, cfg, lambda i: report(method, i / n), times)
    report(method, 1.0)
    return out


def _named(method: str, counters: dict[str, float]) -> dict[str, float]:
    return counters if method == 'kalman' else {f'forward_{k}': v for k, v in counters.items()}


def add_path(result: BagResult, path: PlanarPath, align_distance: float) -> None:
    """Score one more method's path (say, odometry recorded live) into ``result``."""
    result.scores[path.method], aligned = score_path(path, result.truth, align_distance)
    path.extras['xy_aligned'] = aligned
    result.paths[path.method] = path


def _with_ranges(cfg: EstimatorConfig, series: ImuSeries) -> EstimatorConfig:
    cfg = copy.deepcopy(cfg)
    cfg.noise.accel_range = float(series.accel_range or 0.0)
    cfg.noise.gyro_range = float(series.gyro_range or 0.0)
    return cfg
