"""Standstill detection that adapts to the sensor's vibration floor.

A car standing with its engine running shakes its IMU: a cheap or loosely
mounted board reads 0.5–1 m/s² of vibration, a quiet one 0.05. Fixed
thresholds either miss the noisy car's stops or take the quiet car's slow
roll for a stop. Both detectors here compare what they see with what the
sensor showed while standing (its :class:`NoiseFloor`, measured in the still
start): a window's mean acceleration and rate must be as close to standing as
that noise allows, and its spread of |a| no larger than the floor's, with the
configured absolute thresholds as the floor of every test. Window means, not
samples, are tested, so white noise averages out (the SHOE/GLRT idea of the
ZUPT literature, with the noise taken from the data).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .config import StillConfig
from .kernels import window_push

__all__ = ['NoiseFloor', 'StillDetector', 'mean_threshold', 'spread_factor', 'spread_threshold',
           'strict_spread_threshold']

MEAN_SIGMAS = 3.0
"""a window mean may be this many standard errors of the floor's noise from standing"""
SPREAD_FACTOR = 1.25
"""a window's spread of |a| may be at most this many times the floor's"""
SPREAD_SIGMAS = 3.0
"""the variance of |a| may exceed the floor's by this many standard errors of their ratio; many samples
on both sides narrow the margin below :data:`SPREAD_FACTOR` (a cruise on a noisy board shakes only a
little more than its standstill)"""
QUIET_FRACTION = 0.5
"""with no noise floor known, a standstill beyond doubt shakes less than this part of ``still.accel_std``"""
MIN_WINDOW_SAMPLES = 6
"""a window holds at least this many samples (a 10 Hz sensor stretches it to 0.6 s)"""
WINDOW_CAPACITY = 256
"""the still detector's ring starts with room for this many samples, and doubles when full"""


@dataclass(frozen=True)
class NoiseFloor:
    """What the sensor reads while standing, measured over a still stretch.

    ``accel_std``/``gyro_std``: per-axis std of the samples (m/s², rad/s); ``accel_norm_std``: std of
    |a|; ``accel_block_std``/``gyro_block_std``: per-axis std of the means of ``block_s`` blocks, the
    noise a window mean really carries (engine vibration averages out faster than white noise).
    """

    accel_std: np.ndarray
    gyro_std: np.ndarray
    accel_norm_std: float
    accel_block_std: np.ndarray
    gyro_block_std: np.ndarray
    block_s: float
    samples: int = 0
    """how many samples the spreads were measured on (0: unknown)"""

    @classmethod
    def from_moments(cls, var: np.ndarray, block_var: np.ndarray | None, block_samples: float,
                     block_s: float, samples: int = 0) -> NoiseFloor:
        """From the variances of the rows [accel xyz, gyro xyz, |accel|] (:class:`RunningMoments`) of the
        samples and, when there were enough blocks, of the block means; else white noise is assumed."""
        var = np.maximum(np.asarray(var, dtype=float), 0.0)
        white = var / max(block_samples, 1.0)
        block = white if block_var is None else np.maximum(np.asarray(block_var, dtype=float), 0.0)
        return cls(np.sqrt(var[0:3]), np.sqrt(var[3:6]), math.sqrt(float(var[6])), np.sqrt(block[0:3]),
                   np.sqrt(block[3:6]), block_s, int(samples))

    @cached_property
    def accel_block_norm(self) -> float:
        """Norm over the axes of ``accel_block_std``: the noise of one block's mean acceleration."""
        return float(np.linalg.norm(self.accel_block_std))

    @cached_property
    def gyro_block_norm(self) -> float:
        """Norm over the axes of ``gyro_block_std``: the noise of one block's mean rate."""
        return float(np.linalg.norm(self.gyro_block_std))

    def window_s(self, config: StillConfig) -> float:
        """The window the detectors need for their mean tests to keep the configured resolution on this
        noise (a window mean's error shrinks as 1/sqrt(length)), within ``config.max_window_s``."""
        key = (config.window_s, config.max_window_s, config.linear_accel, config.gyro_rate)
        windows = self.__dict__.setdefault('_windows', {})  # asked several times a sample
        if key not in windows:
            needed = max(self._needed(self.accel_block_norm, config.linear_accel),
                         self._needed(self.gyro_block_norm, config.gyro_rate))
            windows[key] = min(max(config.window_s, needed), max(config.max_window_s, config.window_s))
        return windows[key]

    def _needed(self, block_norm: float, threshold: float) -> float:
        if threshold <= 0:
            return math.inf
        return self.block_s * (MEAN_SIGMAS * block_norm / threshold) ** 2

    def mean_error(self, block_norm: float, window_s: float) -> float:
        """Expected norm of the noise in a ``window_s`` mean, from one block's (``*_block_norm``)."""
        return block_norm * math.sqrt(self.block_s / max(window_s, 1e-9))


def mean_threshold(absolute: float, error: float) -> float:
    """How far (norm) a window mean may lie from standing: the configured value, or
    :data:`MEAN_SIGMAS` times the noise ``error`` such a mean carries, whichever is larger."""
    return max(absolute, MEAN_SIGMAS * error)


def spread_factor(floor: NoiseFloor, samples: int | None) -> float:
    """How many times the floor's spread of |a| a stretch of ``samples`` may show and still be standing:
    :data:`SPREAD_SIGMAS` standard errors of the ratio of the two variances (white noise: 2/n each), at
    most :data:`SPREAD_FACTOR`."""
    if samples is None or samples < 2 or floor.samples < 2:
        return SPREAD_FACTOR
    error = math.sqrt(2.0 / (samples - 1) + 2.0 / (floor.samples - 1))
    return min(SPREAD_FACTOR, math.sqrt(1.0 + SPREAD_SIGMAS * error))


def spread_threshold(absolute: float, floor: NoiseFloor | None, samples: int | None = None) -> float:
    """The largest std of |a| over ``samples`` samples that still counts as standing."""
    return absolute if floor is None else max(absolute, spread_factor(floor, samples) * floor.accel_norm_std)


def strict_spread_threshold(absolute: float, floor: NoiseFloor | None, samples: int | None = None) -> float:
    """The std of |a| a standstill shows beyond doubt: no more than the floor's own (or, with no floor
    known, :data:`QUIET_FRACTION` of the configured threshold). Driving shakes a sensor at least twice as
    hard as standing does on every shared drive, at every rate down to 10 Hz."""
    return QUIET_FRACTION * absolute if floor is None else spread_factor(floor, samples) * floor.accel_norm_std


class StillDetector:
    """Windowed still detector on the IMU alone.

    Still when, over the last :attr:`window_s` (and at least :data:`MIN_WINDOW_SAMPLES`): the spread of
    |accel| is small, the mean gravity-free acceleration is small, *and* the mean bias-corrected
    rotation rate is small, each against the larger of its configured threshold and what the
    :class:`NoiseFloor` allows. The acceleration test keeps a smooth pull-away from passing as still;
    the rate test keeps a slow, smooth turn (quiet accelerometer, steady gyro) from passing as still
    (the failure of imu_tools #87). The thresholds are read from ``config`` on every test: changing
    it retunes the detector.
    """

    def __init__(self, config: StillConfig, floor: NoiseFloor | None = None) -> None:
        self.config = config
        self.floor = floor
        self._times = np.empty(WINDOW_CAPACITY)
        self._rows = np.empty((WINDOW_CAPACITY, 8))
        self.reset()

    def reset(self) -> None:
        self._head_count = np.zeros(2, dtype=np.int64)
        """the window's oldest slot in the ring (``_times``, ``_rows``) and how many samples it holds"""
        self._sum = np.zeros(8)

    @property
    def window_s(self) -> float:
        """The window in use: the configured one, longer on a noisy sensor (:meth:`NoiseFloor.window_s`)."""
        return self.config.window_s if self.floor is None else self.floor.window_s(self.config)

    def push(self, t: float, accel_norm: float, rate: np.ndarray, linear_accel: np.ndarray) -> bool:
        if self._head_count[1] == self._times.size:
            self._grow()
        window_push(self._times, self._rows, self._sum, self._head_count, t, accel_norm, rate, linear_accel,
                    self.window_s, MIN_WINDOW_SAMPLES)
        return self.is_still

    def _grow(self) -> None:
        """Twice the room (a window of seconds at a high rate), the samples in order from slot 0."""
        head, count = int(self._head_count[0]), int(self._head_count[1])
        order = (head + np.arange(count)) % self._times.size
        times, rows = np.empty(2 * self._times.size), np.empty((2 * self._times.size, 8))
        times[:count], rows[:count] = self._times[order], self._rows[order]
        self._times, self._rows = times, rows
        self._head_count[0] = 0

    @property
    def _samples(self) -> int:
        return int(self._head_count[1])

    @property
    def _span(self) -> float:
        """From the window's first stamp to its last, s."""
        head, count = int(self._head_count[0]), int(self._head_count[1])
        return float(self._times[(head + count - 1) % self._times.size] - self._times[head]) if count else 0.0

    @property
    def full(self) -> bool:
        return self._samples >= MIN_WINDOW_SAMPLES and self._span >= 0.8 * self.window_s

    @property
    def is_still(self) -> bool:
        if not self.full:
            return False
        c = self.config
        mean = self._sum / self._samples
        std = math.sqrt(max(mean[1] - mean[0] * mean[0], 0.0))
        floor = self.floor
        span = self._span
        rate_error = 0.0 if floor is None else floor.mean_error(floor.gyro_block_norm, span)
        accel_error = 0.0 if floor is None else floor.mean_error(floor.accel_block_norm, span)
        rate, linear = mean[2:5], mean[5:8]
        return (std < spread_threshold(c.accel_std, floor, self._samples)
                and math.sqrt(rate.dot(rate)) < mean_threshold(c.gyro_rate, rate_error)
                and math.sqrt(linear.dot(linear)) < mean_threshold(c.linear_accel, accel_error))
