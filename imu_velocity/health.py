"""The strapdown filter's health: a filter that runs away must say so.

:class:`FilterHealth` watches two things, each against a configured bound
(``health.*``):

- **plausibility**: the speed past what the vehicle can do, the sensor's mount
  tilt past what a mounting can be, a gyro bias that has wandered further from
  the still-start value than any gyro's does, a filter that drives on through a
  standstill the samples alone show for long (no traffic-light wait looks like
  a cruise: driving shakes the sensor well above its standing floor);
- **consistency**: the normalised innovation squared (NIS) of the updates,
  averaged over a window of updates, against its expected value (the degrees
  of freedom): far above it, the filter is surer than it is right.

It only judges. The estimator acts on a fault: it widens the velocity
covariance (so the odometry tells the truth about it), keeps the speed within
the vehicle's limit, and re-initialises at the next standstill.

The judgement is compiled (:func:`health_innovation`, :func:`health_check`, numba) over the filter's
arrays (:class:`~imu_velocity.filter_layout.FilterArrays`: the NIS ring, the fault code and its figures
in the scalars); :class:`FilterHealth` is the Python view of them, and says the fault in words. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .config import HealthConfig
from .filter_layout import (X_FAULT, X_FAULT_A, X_FAULT_B, X_LAST_FAULT, X_LAST_FAULT_A, X_LAST_FAULT_B,
                            X_NIS_DOF, X_NIS_SUM, X_SIZE)
from .strapdown_kernels import covariance_ok

__all__ = ['FilterHealth', 'covariance_ok', 'health_check', 'health_innovation', 'health_reset']

(NO_FAULT, FAULT_COVARIANCE, FAULT_SPEED, FAULT_BACKING, FAULT_STANDING, FAULT_MOUNT, FAULT_GYRO_BIAS,
 FAULT_NIS) = range(8)


@njit(cache=True, inline='always')
def health_reset(scalars: np.ndarray, nis_head_count: np.ndarray) -> None:
    """A fresh start (a re-initialisation): the window and the fault go (the last fault stays)."""
    nis_head_count[0] = nis_head_count[1] = 0
    scalars[X_NIS_SUM] = scalars[X_NIS_DOF] = 0.0
    scalars[X_FAULT] = NO_FAULT


@njit(cache=True, inline='always')
def mean_nis(scalars: np.ndarray) -> float:
    """Mean NIS per degree of freedom over the window (1 for a consistent filter)."""
    return scalars[X_NIS_SUM] / scalars[X_NIS_DOF] if scalars[X_NIS_DOF] else 0.0


@njit(cache=True, inline='always')
def health_innovation(scalars: np.ndarray, nis: np.ndarray, nis_head_count: np.ndarray, window: int, d2: float,
                      dof: int) -> None:
    """One update's NIS into the window (``nis``: a ring of (d2, dof) with room for ``window`` + 1)."""
    if not math.isfinite(d2):
        d2 = 1e12
    capacity = nis.shape[0]
    slot = (nis_head_count[0] + nis_head_count[1]) % capacity
    nis[slot, 0], nis[slot, 1] = d2, dof
    nis_head_count[1] += 1
    scalars[X_NIS_SUM] += d2
    scalars[X_NIS_DOF] += dof
    while nis_head_count[1] > window:
        head = nis_head_count[0]
        scalars[X_NIS_SUM] -= nis[head, 0]
        scalars[X_NIS_DOF] -= nis[head, 1]
        nis_head_count[0] = (head + 1) % capacity
        nis_head_count[1] -= 1


@njit(cache=True, inline='always')
def health_check(scalars: np.ndarray, nis_head_count: np.ndarray, max_speed: float, max_reverse_speed: float,
                 max_mount_shift_deg: float, max_gyro_bias_shift_dps: float, nis_window: int, max_mean_nis: float,
                 speed: float, mount_shift: float, gyro_bias_shift: float, cov_ok: bool, stopped_s: float,
                 backing_speed: float) -> int:
    """The first bound the state breaks (a ``FAULT_*`` code), or 0; a fault stays until :func:`health_reset`,
    its code and figures in the scalars."""
    reason, a, b = NO_FAULT, 0.0, 0.0
    if not cov_ok:
        reason = FAULT_COVARIANCE
    elif speed > max_speed:
        reason, a = FAULT_SPEED, speed
    elif backing_speed > max_reverse_speed:
        reason, a = FAULT_BACKING, backing_speed
    elif stopped_s > 0:
        reason, a, b = FAULT_STANDING, stopped_s, speed
    elif mount_shift > math.radians(max_mount_shift_deg):
        reason, a = FAULT_MOUNT, mount_shift
    elif gyro_bias_shift > math.radians(max_gyro_bias_shift_dps):
        reason, a = FAULT_GYRO_BIAS, gyro_bias_shift
    elif nis_head_count[1] >= nis_window and mean_nis(scalars) > max_mean_nis:
        reason, a = FAULT_NIS, mean_nis(scalars)
    if reason != NO_FAULT:
        scalars[X_FAULT], scalars[X_FAULT_A], scalars[X_FAULT_B] = reason, a, b
        scalars[X_LAST_FAULT], scalars[X_LAST_FAULT_A], scalars[X_LAST_FAULT_B] = reason, a, b
    return reason


def fault_text(code: int, a: float, b: float, c: HealthConfig) -> str | None:
    """A fault code and its figures (:func:`health_check`) in words."""
    if code == FAULT_COVARIANCE:
        return 'covariance not finite or negative'
    if code == FAULT_SPEED:
        return f'speed {a:.1f} m/s past the vehicle limit {c.max_speed:g} m/s'
    if code == FAULT_BACKING:
        return f'backing up at {a:.1f} m/s, past the vehicle limit {c.max_reverse_speed:g} m/s'
    if code == FAULT_STANDING:
        return f'standing {a:.0f} s by the samples while the filter moves at {b:.1f} m/s'
    if code == FAULT_MOUNT:
        return f"mount turned {math.degrees(a):.1f} deg, past {c.max_mount_shift_deg:g} deg"
    if code == FAULT_GYRO_BIAS:
        return f'gyro bias moved {math.degrees(a):.2f} deg/s from the still start, past {c.max_gyro_bias_shift_dps:g} deg/s'
    if code == FAULT_NIS:
        return f'innovations {a:.1f} times their covariance over {c.nis_window} updates'
    return None


class FilterHealth:
    """Feed it each update's NIS (:meth:`innovation`) and the state (:meth:`check`); ``fault`` says why not
    healthy. Its state is the filter's arrays when it is one filter's (``scalars``, ``nis``,
    ``nis_head_count``), else its own."""

    def __init__(self, config: HealthConfig, scalars: np.ndarray | None = None, nis: np.ndarray | None = None,
                 nis_head_count: np.ndarray | None = None) -> None:
        self.config = config
        self.scalars = np.zeros(X_SIZE) if scalars is None else scalars
        self.nis = np.empty((max(config.nis_window + 1, 16), 2)) if nis is None else nis
        self.nis_head_count = np.zeros(2, dtype=np.int64) if nis_head_count is None else nis_head_count

    def reset(self) -> None:
        health_reset(self.scalars, self.nis_head_count)

    @property
    def mean_nis(self) -> float:
        return float(mean_nis(self.scalars))

    @property
    def fault(self) -> str | None:
        return self._text(X_FAULT)

    @property
    def last_fault(self) -> str | None:
        """the latest fault's reason, kept through :meth:`reset` (a re-initialisation can follow at once)"""
        return self._text(X_LAST_FAULT)

    def _text(self, index: int) -> str | None:
        """The fault whose code is at ``index`` of the scalars (its two figures follow it), in words."""
        s = self.scalars
        return fault_text(int(s[index]), float(s[index + 1]), float(s[index + 2]), self.config)

    def innovation(self, d2: float, dof: int) -> None:
        if self.nis.shape[0] <= self.config.nis_window:
            raise ValueError(f'the NIS window of {self.config.nis_window} updates needs a larger ring')
        health_innovation(self.scalars, self.nis, self.nis_head_count, self.config.nis_window, float(d2), int(dof))

    def check(self, speed: float, mount_shift: float, gyro_bias_shift: float, covariance_ok: bool,
              stopped_s: float = 0.0, backing_speed: float = 0.0) -> str | None:
        """The first bound the state breaks, or None (angles in rad, rates in rad/s; ``stopped_s``: how long
        the samples alone have shown a standstill while the filter says it moves, once that is long enough to
        overrule it (else 0); ``backing_speed``: how fast the filter has the vehicle drive backwards, m/s)."""
        c = self.config
        code = health_check(self.scalars, self.nis_head_count, c.max_speed, c.max_reverse_speed,
                            c.max_mount_shift_deg, c.max_gyro_bias_shift_dps, c.nis_window, c.max_mean_nis,
                            float(speed), float(mount_shift), float(gyro_bias_shift), bool(covariance_ok),
                            float(stopped_s), float(backing_speed))
        return fault_text(code, float(self.scalars[X_FAULT_A]), float(self.scalars[X_FAULT_B]), c)
