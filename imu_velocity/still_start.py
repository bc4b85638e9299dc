"""The still-start calibration: the filter waits for the vehicle to stand before it starts.

Samples go in (:meth:`StillStart.add`) until a still stretch of ``calibration.duration_s`` is found, the
stretch standing since the first sample ends after half of that with the vehicle driving off, or
``calibration.max_wait_s`` has passed without either. The stretch's means are the gyro bias, the tilt and the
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
    driven_off: bool = False
    """the stretch ended with the vehicle driving off, before a whole calibration time"""


class StillStart:
    """Feed samples with :meth:`add` until it returns a :class:`StillStartResult`."""

    def __init__(self, config: EstimatorConfig) -> None:
        self.config = config
        self.finder = StillStretch(config.still, start=True)
        self._started: float | None = None
        self._first: StillStretch | None = None
        """the stretch standing since the first sample, as it last grew"""

    @property
    def standing(self) -> bool:
        """Whether the samples so far are one still stretch."""
        return self.finder.stretch.n > 0

    def add(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> StillStartResult | None:
        c = self.config
        if self._started is None:
            self._started = t
        finder = self.finder
        grown = finder.stretch.n
        finder.add(t, accel, gyro)
        if finder.broken == 0 and finder.stretch.n > grown:
            self._first = copy.deepcopy(finder)
        elif finder.broken and self._first is not None:
            # driven off before a whole calibration time: standing at the start for half of it is a still
            # start (a shake that broke it: wait for a whole one, as before)
            first, self._first = self._first, None
            if finder.moved_off and first.stretch.span >= 0.5 * c.calibration.duration_s:
                return self._result(first, still=True, driven_off=True)
        stats = finder.stretch
        still = stats.span >= c.calibration.duration_s
        if not still and t - self._started < c.calibration.max_wait_s:
            return None
        if stats.n == 0:
            stats.add(t, accel, gyro)
        return self._result(finder, still)

    def _result(self, finder: StillStretch, still: bool, driven_off: bool = False) -> StillStartResult:
        stats = finder.stretch
        floor = finder.noise_floor() if still else None
        densities = None
        if still and self.config.noise.adapt_from_still_start and stats.span > 0:
            densities = still_start_densities(stats, floor, self.config.noise)
        result = StillStartResult(copy.deepcopy(stats), still, floor, densities, driven_off)
        self.finder.reset()
        self._first = None
        return result
