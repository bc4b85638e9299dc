"""What the strapdown filter does about its health.

:class:`FaultRecovery` acts on :class:`~imu_velocity.health.FilterHealth`'s judgement: on a fault it
widens the velocity covariance (the odometry says it does not know), keeps the speed within the
vehicle's limit, and re-initialises the filter at the next standstill the samples show. It also makes
the one judgement the filter's own updates cannot: a filter sure it still moves gets no zero-velocity
update at a stop, so a standstill the samples alone show beyond doubt for ``health.standstill_s`` is a
fault of its own. Only a standstill that settles it re-initialises a faulty filter
(:meth:`FaultRecovery.settles_it`; ``health.cautious_reinit`` live, ``smoothing.cautious_reinit`` in the
smoother's passes). ROS-free.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from .calibration import RunningMoments, StillStretch
from .config import EstimatorConfig
from .error_state import V, rotation_angle
from .health import covariance_ok

if TYPE_CHECKING:
    from .strapdown import StrapdownEstimator

__all__ = ['FaultRecovery']

DRIVING_BLOCK_S = 1.0
DRIVING_BLOCKS = 600
"""the seconds of driving remembered (the latest ten minutes)"""
MIN_DRIVING_BLOCKS = 20


class FaultRecovery:
    """Watches one :class:`StrapdownEstimator` sample by sample (:meth:`watch`)."""

    def __init__(self, config: EstimatorConfig, smoother_pass: bool = False) -> None:
        self.config = config
        self.smoother_pass = smoother_pass
        """watching one of the smoother's passes: ``smoothing.cautious_reinit`` applies instead of
        ``health.cautious_reinit`` (each read at every sample, so a node's new setting applies at once); without
        ``smoothing.reverse_limit`` it leaves a pass that backs up free"""
        self.standing = StillStretch(config.still)
        """the current still stretch of the samples alone, whatever the filter believes"""
        self.beyond_doubt = StillStretch(config.still, strict=True)
        """the same, shaking no more than the noise floor itself (:func:`strict_spread_threshold`): evidence
        strong enough to overrule a filter that believes it moves"""
        self.mount_start = np.eye(3)
        self.bg_start = np.zeros(3)
        self._block = RunningMoments()
        self.driving_spread: deque[float] = deque(maxlen=DRIVING_BLOCKS)
        """std of |a| in each of the last seconds the filter took for driving"""

    def restart(self, est: StrapdownEstimator) -> None:
        """The filter (re-)initialised: what it starts from is what later states are judged against."""
        self.mount_start = est.mount.copy()
        self.bg_start = est.bg.copy()
        est.health.reset()

    def watch(self, est: StrapdownEstimator, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
        """Judge the state; on a fault, say so in the covariance, keep the speed physical, and
        re-initialise once the samples show a standstill as long as a still start."""
        c = self.config
        for stretch in (self.standing, self.beyond_doubt):
            stretch.floor = est.noise_floor
            stretch.add(t, accel, gyro)
        speed = est.speed
        shift = rotation_angle(est.mount @ self.mount_start.T)
        was = est.health.fault
        # without a still start there is no bias to have wandered from
        drift = est.bg - self.bg_start
        bias_shift = math.sqrt(drift.dot(drift)) if est.started_still else 0.0
        # no turning test here: a filter that is this far off may have its gyro bias wrong too, and no
        # vehicle turns steadily for that long shaking no more than it does standing
        beyond_doubt = self.beyond_doubt.stretch.span
        stopped = 0.0
        if speed > c.still.max_speed:
            if beyond_doubt < DRIVING_BLOCK_S:  # the samples do not show a standstill either
                self._driving(t, accel, gyro)
            if beyond_doubt >= min(c.health.clear_standstill_s, c.health.standstill_s):
                # the samples overrule the filter sooner where driving has shaken the sensor far harder
                # than standing does
                needed = c.health.clear_standstill_s if self._clearly_quieter() else c.health.standstill_s
                stopped = beyond_doubt if beyond_doubt >= needed else 0.0
        backing = est.backing_speed if c.smoothing.reverse_limit or not self.smoother_pass else 0.0
        est.health.check(speed, shift, bias_shift, covariance_ok(est.P), stopped, backing)
        if est.health.fault is None:
            # a filter that started moving has had no still start: the first standstill beyond doubt and
            # clearly quieter than the driving is one (a noisy sensor shows a steady cruise as standing)
            if not est.started_still and self._clear_standstill(beyond_doubt):
                self._reinitialise(est, t, beyond_doubt)
            return
        if was is None:
            est.counters.faults += 1
            # whatever the filter believed about its speed, it does not know it
            est.P[V, V] = np.diag(np.maximum(np.diag(est.P[V, V]), max(speed, 1.0) ** 2))
        limit = c.health.max_speed
        if speed > limit:
            est.v = est.v * (limit / speed)
        if backing > c.health.max_reverse_speed:
            est.hold_backing_speed(c.health.max_reverse_speed)
        if not covariance_ok(est.P):
            est.P = np.diag(np.where(np.isfinite(np.diag(est.P)), np.abs(np.diag(est.P)), 1e6))
        cautious = c.smoothing.cautious_reinit if self.smoother_pass else c.health.cautious_reinit
        if cautious and not self.settles_it(est, beyond_doubt):
            return
        self._reinitialise(est, t, beyond_doubt)

    def _reinitialise(self, est: StrapdownEstimator, t: float, beyond_doubt: float) -> None:
        """Start the filter again from the standstill the samples show, once it spans a still start."""
        c = self.config
        if beyond_doubt >= c.calibration.duration_s:
            est.reinitialise(t, self.beyond_doubt)
            self.standing.reset()
        elif self.standing_for(est) >= c.calibration.duration_s:
            est.reinitialise(t, self.standing)
            self.beyond_doubt.reset()

    def settles_it(self, est: StrapdownEstimator, beyond_doubt: float) -> bool:
        """Whether the standstill so far is one a cautious filter re-initialises at (``*.cautious_reinit``):
        beyond doubt for the calibration time and clearly quieter than the driving (:meth:`_clearly_quieter`),
        or standing for ``health.standstill_s``. A noisy sensor shows a steady cruise as standing for seconds."""
        c = self.config
        if max(beyond_doubt, self.standing_for(est)) >= c.health.standstill_s:
            return True
        return self._clear_standstill(beyond_doubt)

    def _clear_standstill(self, beyond_doubt: float) -> bool:
        """Beyond doubt for the calibration time and clearly quieter than the driving."""
        return beyond_doubt >= self.config.calibration.duration_s and self._clearly_quieter()

    def _driving(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
        """One sample of what the filter takes for driving: the spread of |a| per second of it."""
        block = self._block
        block.add(t, accel, gyro)
        if block.span >= DRIVING_BLOCK_S:
            self.driving_spread.append(block.norm_std)
            block.reset()

    def _clearly_quieter(self) -> bool:
        """Whether a standstill beyond doubt shakes less than half what the quietest tenth of driving did."""
        if len(self.driving_spread) < MIN_DRIVING_BLOCKS:
            return False
        quiet_driving = float(np.percentile(self.driving_spread, 10))
        return self.beyond_doubt.stretch.norm_std < 0.5 * quiet_driving

    def standing_for(self, est: StrapdownEstimator) -> float:
        """How long the samples alone have stood still, not turning (within the gyro bias's doubt), s."""
        return self.standing.still_span(est.bg, est.turn_tolerance)
