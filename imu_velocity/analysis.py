"""Runs every integration method on a recording and scores it against ground truth.

ROS-free: takes an :class:`ImuSeries` (and :class:`GroundTruth`), returns
plain results that ``report`` writes out and the comparison node publishes.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from .config import CompareConfig, EstimatorConfig
from .deadreckoning import (BASELINE_METHODS, baseline_offsets, clocked_times, integral_into, smoothed_into,
                            strapdown_into, thesis_into)
from .kalman import ThesisKalmanConfig
from .path_score import MethodScore, PathSink, align_to_truth, finite_or_none, score_path
from .types import GroundTruth, ImuSeries, PlanarPath

__all__ = ['BagResult', 'MethodScore', 'add_path', 'align_to_truth', 'compare_recording', 'score_path',
           'speed_rms_error']

METHOD_ORDER = ('trapezoidal', 'triangles', 'triangles_pchip', 'kalman_thesis', 'kalman_forward', 'kalman')
ESTIMATOR_METHODS = ('kalman_forward', 'kalman')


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
            truth = {'distance_m': finite_or_none(self.truth.distance),
                     'end_xy': [float(end[0]), float(end[1])] if end is not None else None}
        return {'bag': self.bag, 'samples': len(self.series), 'duration_s': float(self.series.duration),
                'skipped': list(self.series.skipped),
                'truth': truth, 'methods': {name: s.as_dict() for name, s in self.scores.items()}}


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
                      methods: tuple[str, ...] = METHOD_ORDER, threads: int = 1, keep_paths: bool = True) -> BagResult:
    """Every method on one recording: 2-D path, velocity, distance, scores. Samples no IMU gives are
    left out and said in the series' ``skipped`` (:meth:`ImuSeries.usable`); bad stamps or fewer than
    three usable samples raise an ImuVelocityError naming the recording. With ``threads`` > 1 the
    baselines and the forward filter (``kalman_forward``) run in a thread beside the smoother (``kalman``);
    the results are the same either way. Each path is scored at full rate as it is made
    (:class:`~imu_velocity.path_score.PathSink`); ``keep_paths=False`` keeps only a thinned copy of each
    (what the scores need is all a summary needs; figures and the odometry bag want them whole)."""
    series = _with_gaps_said(series.usable(min_samples=3), estimator.max_dt)
    report = progress or (lambda _m, _f: None)
    unknown = [m for m in methods if m not in METHOD_ORDER]
    if unknown:
        raise ValueError(f'unknown method {unknown[0]!r}; known: {", ".join(METHOD_ORDER)}')
    methods = tuple(m for m in methods if m != 'kalman_forward' or config.forward)
    filters = [m for m in methods if m in ESTIMATOR_METHODS]
    cfg = _with_ranges(estimator, series) if series.accel_range and not estimator.noise.accel_range else estimator
    times = clocked_times(series, cfg) if filters else None  # the stamps through the sample clock, once for both
    made: dict[str, tuple[PlanarPath, MethodScore]] = {}
    counters_of: dict[str, dict[str, float]] = {}

    def sink(method: str) -> PathSink:
        return PathSink(method, truth, config.align_distance_m, keep_paths)

    def baselines() -> None:
        others = [m for m in methods if m not in ESTIMATOR_METHODS]
        offsets = baseline_offsets(series, config.baseline_calibration, estimator) if others else None
        for method in others:
            report(method, 0.0)
            into = sink(method)
            if method == 'kalman_thesis':
                thesis_into(into, series.t, series.accel, series.gyro, ThesisKalmanConfig(
                    thesis_noise=config.thesis_noise, seed=config.seed), estimator.initial_speed, offsets)
            else:
                integral_into(into, series.t, series.accel, series.gyro, BASELINE_METHODS[method](config),
                              estimator.initial_speed, offsets)
            made[method] = into.finish()
            report(method, 1.0)

    def strapdown(method: str) -> None:
        into = sink(method)
        counters_of[method] = _strapdown_path(into, series, cfg, times, report)
        made[method] = into.finish()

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
    return BagResult(name, series, truth, {m: made[m][0] for m in methods}, {m: made[m][1] for m in methods},
                     counters)


def _strapdown_path(sink: PathSink, series: ImuSeries, cfg: EstimatorConfig, times: np.ndarray,
                    report: Callable[[str, float], None]) -> dict[str, float]:
    method = sink.method
    report(method, 0.0)
    n = max(len(series), 1)
    run = smoothed_into if method == 'kalman' else strapdown_into
    counters = run(sink, series, cfg, lambda i: report(method, i / n), times)
    report(method, 1.0)
    return counters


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
