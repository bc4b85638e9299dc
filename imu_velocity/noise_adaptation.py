"""Noise from the data: what the filter takes for its sensor's noise, from the samples themselves.

A noisy or loosely mounted board must not be trusted like a quiet one. A still start shows the noise
directly (:func:`still_start_densities`); a start that was not still learns it while it drives, and its
noise floor at its first stop (:class:`MovingStartLearner`). The estimator raises its configured noise
densities to what is learnt here, never lowers them. ROS-free.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .calibration import RunningMoments, StillStretch
from .config import EstimatorConfig, NoiseConfig
from .floor_tracking import quiet_fraction
from .standstill import NoiseFloor

__all__ = ['MovingStartLearner', 'QuietestDriving', 'still_start_densities']

QuietestDriving = Callable[[float], float]


def still_start_densities(stats: RunningMoments, floor: NoiseFloor, noise: NoiseConfig) -> tuple[float, float]:
    """(accelerometer, gyro) white noise densities a still stretch shows, each at least the configured one.

    White noise of density N sampled at fs spreads N² fs / 2 over each sample. The gyro's vibration averages
    out within a detector window; what tilts the filter is the noise left in the window means (white noise
    of density N leaves N² / 2T in a T-long mean), so the gyro's is taken from the floor's block means.
    """
    fs = (stats.n - 1) / stats.span
    accel = max(noise.accel_noise_density, math.sqrt(float(np.mean(stats.var[0:3])) * 2.0 / fs))
    gyro = max(noise.gyro_noise_density, float(np.sqrt(np.mean(floor.gyro_block_std**2) * 2.0 * floor.block_s)))
    return accel, gyro


class MovingStartLearner:
    """Feed it the samples of a filter that did not start still (:meth:`add`); ``floor`` and
    ``accel_density`` are set once learnt."""

    def __init__(self, config: EstimatorConfig, quietest_driving: QuietestDriving | None = None) -> None:
        self.config = config
        self.quietest_driving = quietest_driving
        """the quietest tenth of the driving's spread of |a| before a still stretch from a given time (NaN: too
        little driving to tell; :func:`imu_velocity.recovery.quietest_driving`)"""
        self._quietest: tuple[float, float] = (math.nan, math.nan)
        """(the stretch's start, its quietest driving): the stretch is weighed on every sample, the driving
        before it only once"""
        self.floor: NoiseFloor | None = None
        self.accel_density: float | None = None
        self._first_stop = StillStretch(config.still, start=True)
        self._steps = RunningMoments()
        self._last_accel: np.ndarray | None = None

    def add(self, t: float, accel: np.ndarray, gyro: np.ndarray, speed: float, faulty: bool = False) -> None:
        """A sample, with the filter's speed then and whether its health monitor has found it faulty (its speed
        is then no evidence either way)."""
        if self.floor is None:
            self._learn_floor(t, accel, gyro, speed, faulty)
        if self.accel_density is None and self.config.noise.adapt_from_still_start:
            self._learn_noise(t, accel)

    def _learn_floor(self, t: float, accel: np.ndarray, gyro: np.ndarray, speed: float, faulty: bool) -> None:
        """At the first stop that looks like one (a still stretch of the calibration's length, as loose
        as a still start may be) while the filter's own speed allows standing, and that shakes the sensor less
        than the quietest tenth of the driving before it did: a filter that started moving has had no stop to
        learn its gyro bias from, its speed may drift to nothing on a steady cruise, and a floor learnt there
        takes the rest of the cruise for standing. A faulty filter's speed neither keeps it from a stop (without a
        floor, a noisy board shows no stop to the tests that would end the fault) nor is evidence of one
        (:data:`~imu_velocity.floor_tracking.CLEARLY_QUIETER`); a stretch of ``health.standstill_s`` is judged with
        the detector's own margin (:func:`~imu_velocity.floor_tracking.quiet_fraction`, the rule by which a filter
        with a floor takes a new one at a stop)."""
        finder = self._first_stop
        finder.add(t, accel, gyro)
        stretch = finder.stretch
        slow = speed < self.config.still.max_speed
        fraction = quiet_fraction(stretch.span, slow, self.config.health.standstill_s)
        if not slow and not faulty:
            finder.reset()
        elif stretch.span >= self.config.calibration.duration_s and self._quieter_than_driving(stretch, fraction):
            self.floor = finder.noise_floor()

    def _quieter_than_driving(self, stretch: RunningMoments, fraction: float) -> bool:
        """Whether the stretch shakes less than ``fraction`` of the quietest tenth of the driving before it."""
        if self.quietest_driving is None:
            return True
        if self._quietest[0] != stretch.t0:
            self._quietest = (stretch.t0, self.quietest_driving(stretch.t0))
        quietest = self._quietest[1]
        return math.isnan(quietest) or stretch.norm_std < fraction * quietest

    def _learn_noise(self, t: float, accel: np.ndarray) -> None:
        """From the sample-to-sample differences of the first calibration time of driving: white noise
        and vibration pass, the vehicle's own smooth acceleration does not."""
        if self._last_accel is not None:
            self._steps.add(t, accel - self._last_accel, np.zeros(3))
        self._last_accel = accel
        steps = self._steps
        if steps.span >= self.config.calibration.duration_s and steps.n > 1:
            fs = (steps.n - 1) / steps.span
            white_var = float(np.mean(steps.var[0:3])) / 2.0
            self.accel_density = math.sqrt(white_var * 2.0 / fs)
