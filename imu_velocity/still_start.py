"""The still-start calibration: the filter waits for the vehicle to stand before it starts.

Samples go in (:meth:`StillStart.add`) until a still stretch of ``calibration.duration_s`` is found, or
``calibration.max_wait_s`` has passed without one. The stretch's means are the gyro bias, the tilt and the
accelerometer offset along gravity; its spread is the noise floor the standstill detectors judge later
stops by (:class:`~imu_velocity.standstill.NoiseFloor`) and, where ``noise.adapt_from_still_start``, the
noise the filter assumes (:func:`~imu_velocity.noise_adaptation.still_start_densities`). ROS-free.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from .calibration import RunningMoments, StillStretch
from .config import EstimatorConfig
from .noise_adaptation import still_start_densities
from .standstill import NoiseFloor

__all__ = ['StillStart', 'StillStartResult']


@dataclass(frozen=True)
class StillStartResult:
    """What the wait ended with: the stretch to start from, and what a still one showed."""

    stats: RunningMoments
    still: bool
    """whether the stretch stood for the calibration's whole duration (else the wait timed out)"""
    floor: NoiseFloor | None = None
    densities: tuple[float, float] | None = None
    """(accelerometer, gyro) noise densities learnt from the stretch, where adapted"""


class StillStart:
    """Feed samples with :meth:`add` until it returns a :class:`StillStartResult`."""

    def __init__(self, config: EstimatorConfig) -> None:
        self.config = config
        self.finder = StillStretch(config.still, start=True)
        self._started: float | None = None

    @property
    def standing(self) -> bool:
        """Whether the samples so far are one still stretch."""
        return self.finder.stretch.n > 0

    def add(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> StillStartResult | None:
        c = self.config
        if self._started is None:
            self._started = t
        finder = self.finder
        finder.add(t, accel, gyro)
        stats = finder.stretch
        still = stats.span >= c.calibration.duration_s
        if not still and t - self._started < c.calibration.max_wait_s:
            return None
        if stats.n == 0:
            stats.add(t, accel, gyro)
        floor = finder.noise_floor() if still else None
        densities = None
        if still and c.noise.adapt_from_still_start and stats.span > 0:
            densities = still_start_densities(stats, floor, c.noise)
        result = StillStartResult(copy.deepcopy(stats), still, floor, densities)
        finder.reset()
        return result
