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
from .filter_layout import pack_still
from .kernels import window_push
from .standstill_kernels import (FLOOR_SIZE, MEAN_SIGMAS, MIN_WINDOW_SAMPLES, QUIET_FRACTION, SPREAD_FACTOR,
                                 SPREAD_SIGMAS, detector_full, detector_is_still, floor_mean_error, floor_window_s,
                                 mean_threshold)
from .standstill_kernels import spread_factor as _spread_factor
from .standstill_kernels import spread_threshold as _spread_threshold
from .standstill_kernels import strict_spread_threshold as _strict_spread_threshold

__all__ = ['MEAN_SIGMAS', 'MIN_WINDOW_SAMPLES', 'QUIET_FRACTION', 'SPREAD_FACTOR', 'SPREAD_SIGMAS', 'NoiseFloor',
           'StillDetector', 'mean_threshold', 'packed_floor', 'spread_factor', 'spread_threshold',
           'strict_spread_threshold']

NO_FLOOR = np.zeros(FLOOR_SIZE)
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

    @cached_property
    def packed(self) -> np.ndarray:
        """The floor as :mod:`imu_velocity.standstill_kernels` reads it (``FLOOR_SIZE`` values)."""
        return np.concatenate([self.accel_std, self.gyro_std, [self.accel_norm_std], self.accel_block_std,
                               self.gyro_block_std, [self.block_s, self.samples, self.accel_block_norm,
                                                     self.gyro_block_norm]]).astype(float)

    def window_s(self, config: StillConfig) -> float:
        """The window the detectors need for their mean tests to keep the configured resolution on this
        noise (a window mean's error shrinks as 1/sqrt(length)), within ``config.max_window_s``."""
        return float(floor_window_s(self.packed, pack_still(config)))

    def mean_error(self, block_norm: float, window_s: float) -> float:
        """Expected norm of the noise in a ``window_s`` mean, from one block's (``*_block_norm``)."""
        return float(floor_mean_error(self.packed, block_norm, window_s))


def spread_factor(floor: NoiseFloor, samples: int | None) -> float:
    """How many times the floor's spread of |a| a stretch of ``samples`` may show and still be standing:
    :data:`SPREAD_SIGMAS` standard errors of the ratio of the two variances (white noise: 2/n each), at
    most :data:`SPREAD_FACTOR`."""
    return float(_spread_factor(floor.packed, -1.0 if samples is None else float(samples)))


def spread_threshold(absolute: float, floor: NoiseFloor | None, samples: int | None = None) -> float:
    """The largest std of |a| over ``samples`` samples that still counts as standing."""
    return float(_spread_threshold(absolute, floor is not None, packed_floor(floor), _count(samples)))


def strict_spread_threshold(absolute: float, floor: NoiseFloor | None, samples: int | None = None) -> float:
    """The std of |a| a standstill shows beyond doubt: no more than the floor's own (or, with no floor
    known, :data:`QUIET_FRACTION` of the configured threshold). Driving shakes a sensor at least twice as
    hard as standing does on every shared drive, at every rate down to 10 Hz."""
    return float(_strict_spread_threshold(absolute, floor is not None, packed_floor(floor), _count(samples)))


def packed_floor(floor: NoiseFloor | None) -> np.ndarray:
    """The floor as the compiled tests read it (zeros, unused, when there is none)."""
    return NO_FLOOR if floor is None else floor.packed


def _count(samples: int | None) -> float:
    return -1.0 if samples is None else float(samples)


class StillDetector:
    """Windowed still detector on the IMU alone.

    Still when, over the last :attr:`window_s` (and at least :data:`MIN_WINDOW_SAMPLES`): the spread of
    |accel| is small, the mean gravity-free acceleration is small, *and* the mean bias-corrected
    rotation rate is small, each against the larger of its configured threshold and what the
    :class:`NoiseFloor` allows. The acceleration test keeps a smooth pull-away from passing as still;
    the rate test keeps a slow, smooth turn (quiet accelerometer, steady gyro) from passing as still
    (the failure of imu_tools #87). The thresholds are read from ``config`` on every test: changing
    it retunes the detector. Its window is a ring of stamps and rows [|a|, |a|^2, rate xyz, gravity-free
    accel xyz] with their running sums (``times``, ``rows``, ``sums``, ``head_count``: oldest slot, length),
    which the filter's compiled path shares.
    """

    def __init__(self, config: StillConfig, floor: NoiseFloor | None = None) -> None:
        self.config = config
        self.floor = floor
        self.times = np.empty(WINDOW_CAPACITY)
        self.rows = np.empty((WINDOW_CAPACITY, 8))
        self.sums = np.zeros(8)
        self.head_count = np.zeros(2, dtype=np.int64)

    def reset(self) -> None:
        self.head_count[:] = 0
        self.sums[:] = 0.0

    @property
    def window_s(self) -> float:
        """The window in use: the configured one, longer on a noisy sensor (:meth:`NoiseFloor.window_s`)."""
        return self.config.window_s if self.floor is None else self.floor.window_s(self.config)

    @property
    def has_room(self) -> bool:
        return self.head_count[1] < self.times.size

    def push(self, t: float, accel_norm: float, rate: np.ndarray, linear_accel: np.ndarray) -> bool:
        if not self.has_room:
            self.grow()
        window_push(self.times, self.rows, self.sums, self.head_count, t, accel_norm, rate, linear_accel,
                    self.window_s, MIN_WINDOW_SAMPLES)
        return self.is_still

    def grow(self) -> None:
        """Twice the room (a window of seconds at a high rate), the samples in order from slot 0."""
        head, count = int(self.head_count[0]), int(self.head_count[1])
        order = (head + np.arange(count)) % self.times.size
        times, rows = np.empty(2 * self.times.size), np.empty((2 * self.times.size, 8))
        times[:count], rows[:count] = self.times[order], self.rows[order]
        self.times, self.rows = times, rows
        self.head_count[0] = 0

    @property
    def full(self) -> bool:
        return bool(detector_full(self.times, self.head_count, pack_still(self.config), self.floor is not None,
                                  packed_floor(self.floor)))

    @property
    def is_still(self) -> bool:
        return bool(detector_is_still(self.times, self.sums, self.head_count, pack_still(self.config),
                                      self.floor is not None, packed_floor(self.floor)))
