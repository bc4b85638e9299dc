"""Realistic changes to a recording, for the robustness suite (``bench/robustness.py``).

Each function takes an :class:`ImuSeries` and its :class:`GroundTruth` and
returns both changed the way a different car, board or logger would change
them; randomness comes from the ``rng`` passed in, so a suite is repeatable.
ROS-free, like the rest of the math.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from .rotation import exp_so3
from .types import GroundTruth, ImuSeries

__all__ = [
    'PERTURBATIONS',
    'Perturbation',
    'START_AT',
    'add_white_noise',
    'add_biases',
    'back_to_back',
    'block_average',
    'change_named',
    'insert_idle',
    'jitter_and_drop',
    'longest_truth_stop',
    'start_at',
    'start_engine',
    'start_moving',
    'tilt_mount',
    'turn_sideways',
]

Perturbation = Callable[[ImuSeries, GroundTruth, np.random.Generator], tuple[ImuSeries, GroundTruth]]


def _series(series: ImuSeries, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray) -> ImuSeries:
    """The recording rewritten: new samples, so no exact recorded stamps."""
    return replace(series, t=t, accel=accel, gyro=gyro, stamp_ns=None)


def _turned(series: ImuSeries, angles: np.ndarray) -> ImuSeries:
    """The sensor turned in the vehicle by the rotation vector ``angles`` (rad): its readings rotated with it."""
    sensor_from_body = exp_so3(angles).T
    return _series(series, series.t, series.accel @ sensor_from_body.T, series.gyro @ sensor_from_body.T)


def longest_truth_stop(truth: GroundTruth, first: bool = True, min_s: float = 2.0,
                       speed: float = 0.05) -> tuple[float, float] | None:
    """(start, end) stamps of the first (or the longest) stretch the truth stands still for at least ``min_s``."""
    if truth.speed is None or truth.t.size < 2:
        return None
    still = truth.speed < speed
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(int), [0]])))
    stops = [(truth.t[a], truth.t[b - 1]) for a, b in zip(edges[0::2], edges[1::2])
             if truth.t[b - 1] - truth.t[a] >= min_s]
    if not stops:
        return None
    return stops[0] if first else max(stops, key=lambda s: s[1] - s[0])


def insert_idle(series: ImuSeries, truth: GroundTruth, rng: np.random.Generator,
                seconds: float = 60.0) -> tuple[ImuSeries, GroundTruth]:
    """A long standstill made of the drive's own still samples (engine idling as it idled there),
    inserted in the first stop the truth shows: blocks of that stop's samples in random order."""
    stop = longest_truth_stop(truth)
    if stop is None:
        raise ValueError(f'{series.source}: the truth shows no stop to take idle samples from')
    margin = min(0.5, 0.2 * (stop[1] - stop[0]))
    inside = np.flatnonzero((series.t >= stop[0] + margin) & (series.t <= stop[1] - margin))
    dt = float(np.median(np.diff(series.t)))
    block = max(int(round(0.5 / dt)), 2)
    starts = np.arange(inside[0], inside[-1] - block + 1, block)
    if starts.size == 0:
        raise ValueError(f'{series.source}: its first stop is too short to take idle samples from')
    count = int(math.ceil(seconds / dt))
    picks = np.concatenate([np.arange(s, s + block) for s in rng.choice(starts, count // block + 1)])[:count]
    at = int(inside[inside.size // 2])
    t_insert = series.t[at] + dt * np.arange(1, count + 1)
    shift = t_insert[-1] - series.t[at]
    t = np.concatenate([series.t[:at + 1], t_insert, series.t[at + 1:] + shift])
    accel = np.concatenate([series.accel[:at + 1], series.accel[picks], series.accel[at + 1:]])
    gyro = np.concatenate([series.gyro[:at + 1], series.gyro[picks], series.gyro[at + 1:]])
    later = truth.t > series.t[at]
    truth_t = np.where(later, truth.t + shift, truth.t)
    return _series(series, t, accel, gyro), replace(truth, t=truth_t)


def block_average(series: ImuSeries, truth: GroundTruth, rng: np.random.Generator,
                  rate_hz: float = 25.0) -> tuple[ImuSeries, GroundTruth]:
    """A slower logger: the samples averaged in blocks of 1/rate (as a sensor's own DLPF and decimation do)."""
    bins = np.floor((series.t - series.t[0]) * rate_hz).astype(np.int64)
    edges = np.flatnonzero(np.diff(bins)) + 1
    starts = np.concatenate([[0], edges])
    counts = np.diff(np.concatenate([starts, [len(series)]]))

    def mean(x: np.ndarray) -> np.ndarray:
        return np.add.reduceat(x, starts, axis=0) / (counts if x.ndim == 1 else counts[:, None])

    return _series(series, mean(series.t), mean(series.accel), mean(series.gyro)), truth


def tilt_mount(series: ImuSeries, truth: GroundTruth, rng: np.random.Generator,
               degrees: float = 4.0) -> tuple[ImuSeries, GroundTruth]:
    """A sensor taped on crooked: roll, pitch and yaw of up to ``degrees`` each, random signs."""
    angles = np.radians(degrees) * rng.uniform(0.6, 1.0, 3) * rng.choice([-1.0, 1.0], 3)
    return _turned(series, angles), truth


def turn_sideways(series: ImuSeries, truth: GroundTruth, rng: np.random.Generator,
                  degrees: float = 10.0) -> tuple[ImuSeries, GroundTruth]:
    """A board fitted sideways: its x axis 90° left or right of forward (give or take ``degrees``), and
    ``degrees``/3 crooked in roll and pitch."""
    yaw = math.copysign(90.0, rng.choice([-1.0, 1.0])) + rng.uniform(-degrees, degrees)
    angles = np.radians(np.array([*(rng.uniform(-degrees, degrees, 2) / 3.0), yaw]))
    return _turned(series, angles), truth


def add_biases(series: ImuSeries, truth: GroundTruth, rng: np.random.Generator,
               accel_mg: tuple[float, float, float] = (50.0, 50.0, 80.0),
               gyro_dps: float = 3.0) -> tuple[ImuSeries, GroundTruth]:
    """Constant offsets within the MPU-6050 datasheet (zero-g ±50 mg x/y, ±80 mg z; ZRO a few °/s)."""
    accel_bias = np.asarray(accel_mg) * 1e-3 * 9.80665 * rng.uniform(0.5, 1.0, 3) * rng.choice([-1.0, 1.0], 3)
    gyro_bias = np.radians(gyro_dps) * rng.uniform(0.5, 1.0, 3) * rng.choice([-1.0, 1.0], 3)
    return _series(series, series.t, series.accel + accel_bias, series.gyro + gyro_bias), truth


def add_white_noise(series: ImuSeries, truth: GroundTruth, rng: np.random.Generator,
                    accel_std: float = 0.4, gyro_std: float = 0.01) -> tuple[ImuSeries, GroundTruth]:
    """A cheaper or loosely mounted board: white noise per axis (m/s², rad/s)."""
    n = len(series)
    return _series(series, series.t, series.accel + rng.normal(0.0, accel_std, (n, 3)),
                   series.gyro + rng.normal(0.0, gyro_std, (n, 3))), truth


def start_engine(series: ImuSeries, truth: GroundTruth, rng: np.random.Generator, accel_std: float = 0.4,
                 gyro_std: float = 0.01, lead_s: tuple[float, float] = (3.0, 8.0)) -> tuple[ImuSeries, GroundTruth]:
    """The logger switched on before the engine: a quiet still start, then the engine's vibration (white noise
    per axis, m/s², rad/s, as :func:`add_white_noise`) from a few seconds (``lead_s``) before the car drives off
    to the end. A drive that does not start standing has its engine running throughout."""
    stop = longest_truth_stop(truth)
    on = np.ones(len(series), dtype=bool)
    if stop is not None and stop[0] <= truth.t[0] + 1.0:
        on = series.t >= stop[1] - rng.uniform(*lead_s)
    n = int(on.sum())
    accel, gyro = series.accel.copy(), series.gyro.copy()
    accel[on] += rng.normal(0.0, accel_std, (n, 3))
    gyro[on] += rng.normal(0.0, gyro_std, (n, 3))
    return _series(series, series.t, accel, gyro), truth


def jitter_and_drop(series: ImuSeries, truth: GroundTruth, rng: np.random.Generator,
                    jitter_s: float = 0.003, drop_fraction: float = 0.03) -> tuple[ImuSeries, GroundTruth]:
    """A logger's irregular timing: stamps jittered by a few ms, a few percent of the samples lost."""
    keep = rng.random(len(series)) >= drop_fraction
    keep[0] = True
    t = series.t[keep] + rng.uniform(-jitter_s, jitter_s, int(keep.sum()))
    order = np.argsort(t, kind='stable')
    t = t[order]
    t = np.maximum.accumulate(t)
    t = t + 1e-7 * np.arange(t.size)  # equal stamps after sorting stay strictly increasing
    return _series(series, t, series.accel[keep][order], series.gyro[keep][order]), truth


def back_to_back(series: ImuSeries, truth: GroundTruth, rng: np.random.Generator,
                 pause_s: float = 1.0) -> tuple[ImuSeries, GroundTruth]:
    """The drive twice in one recording, the second a pause after the first (one long run of the filter)."""
    shift = series.t[-1] - series.t[0] + pause_s
    t = np.concatenate([series.t, series.t + shift])
    accel = np.concatenate([series.accel, series.accel])
    gyro = np.concatenate([series.gyro, series.gyro])
    end = truth.xy[-1] - truth.xy[0] if truth.has_path else np.zeros(2)
    yaw_end = float(truth.yaw[-1] - truth.yaw[0]) if truth.yaw is not None and truth.yaw.size else 0.0
    c, s = math.cos(yaw_end), math.sin(yaw_end)
    second = (truth.xy - truth.xy[0]) @ np.array([[c, s], [-s, c]]) + truth.xy[0] + end
    truth2 = GroundTruth(
        np.concatenate([truth.t, truth.t + shift]), np.concatenate([truth.xy, second]),
        None if truth.speed is None else np.concatenate([truth.speed, truth.speed]),
        None if truth.yaw is None else np.concatenate([truth.yaw, truth.yaw + yaw_end]),
        None if truth.distance_m is None else 2.0 * truth.distance_m)
    return _series(series, t, accel, gyro), truth2


def start_at(series: ImuSeries, truth: GroundTruth, start: float) -> tuple[ImuSeries, GroundTruth]:
    """The recording from stamp ``start`` on (a logger switched on then)."""
    keep, kept = series.t >= start, truth.t >= start
    cut = replace(series, t=series.t[keep], accel=series.accel[keep], gyro=series.gyro[keep],
                  stamp_ns=None if series.stamp_ns is None else series.stamp_ns[keep])
    return cut, GroundTruth(truth.t[kept], truth.xy[kept], None if truth.speed is None else truth.speed[kept],
                            None if truth.yaw is None else truth.yaw[kept])


def start_moving(series: ImuSeries, truth: GroundTruth, rng: np.random.Generator,
                 min_speed: float = 2.0) -> tuple[ImuSeries, GroundTruth]:
    """The recording from a random instant in its middle half where the truth drives at ``min_speed`` or
    more (a logger switched on while driving): run it with ``--initial-speed`` = the truth's first speed."""
    if truth.speed is None or truth.t.size < 2:
        return series, truth
    lo, hi = np.quantile(series.t, [0.25, 0.75])
    speed = np.interp(series.t, truth.t, truth.speed)
    candidates = np.flatnonzero((series.t >= lo) & (series.t <= hi) & (speed >= min_speed))
    if candidates.size == 0:
        return series, truth
    return start_at(series, truth, float(series.t[int(rng.choice(candidates))]))


START_AT = 'start_at_'
"""``start_at_F``: the recording from fraction F of its span on (:func:`change_named`)"""


def change_named(name: str) -> Perturbation:
    """A change by name: one of :data:`PERTURBATIONS`, or ``start_at_F`` (the recording from fraction F of
    its span on, moving or standing there)."""
    if name in PERTURBATIONS:
        return PERTURBATIONS[name]
    if name.startswith(START_AT):
        try:
            fraction = float(name[len(START_AT):])
        except ValueError:
            fraction = -1.0
        if 0.0 <= fraction < 1.0:
            return lambda series, truth, rng: start_at(
                series, truth, float(series.t[0] + fraction * (series.t[-1] - series.t[0])))
    raise KeyError(f'no change {name!r}: expected one of {", ".join(PERTURBATIONS)} or {START_AT}F, 0 <= F < 1')


def _at_rate(rate_hz: float) -> Perturbation:
    return lambda series, truth, rng: block_average(series, truth, rng, rate_hz)


PERTURBATIONS: dict[str, Perturbation] = {
    'idle_60s': insert_idle,
    'rate_50hz': _at_rate(50.0),
    'rate_25hz': _at_rate(25.0),
    'rate_10hz': _at_rate(10.0),
    'crooked_mount': tilt_mount,
    'datasheet_bias': add_biases,
    'white_noise': add_white_noise,
    'jitter_drop': jitter_and_drop,
    'back_to_back': back_to_back,
    'start_moving': start_moving,
    'engine_start': start_engine,
    'sideways_mount': turn_sideways,
}
"""Every class of change the suite applies, by name."""
