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
the vehicle's limit, and re-initialises at the next standstill. ROS-free.
"""

from __future__ import annotations

import math
from collections import deque

from .config import HealthConfig
from .strapdown_kernels import covariance_ok

__all__ = ['FilterHealth', 'covariance_ok']


class FilterHealth:
    """Feed it each update's NIS (:meth:`innovation`) and the state (:meth:`check`); ``fault`` says why not healthy."""

    def __init__(self, config: HealthConfig) -> None:
        self.config = config
        self._nis: deque[tuple[float, int]] = deque()
        self._sum = 0.0
        self._dof = 0
        self.fault: str | None = None
        self.last_fault: str | None = None
        """the latest fault's reason, kept through :meth:`reset` (a re-initialisation can follow at once)"""

    def reset(self) -> None:
        """A fresh start (a re-initialisation): the window and the fault go."""
        self._nis.clear()
        self._sum = 0.0
        self._dof = 0
        self.fault = None

    @property
    def mean_nis(self) -> float:
        """Mean NIS per degree of freedom over the window (1 for a consistent filter)."""
        return self._sum / self._dof if self._dof else 0.0

    def innovation(self, d2: float, dof: int) -> None:
        if not math.isfinite(d2):
            d2 = 1e12
        self._nis.append((d2, dof))
        self._sum += d2
        self._dof += dof
        while len(self._nis) > self.config.nis_window:
            old, k = self._nis.popleft()
            self._sum -= old
            self._dof -= k

    def check(self, speed: float, mount_shift: float, gyro_bias_shift: float, covariance_ok: bool,
              stopped_s: float = 0.0, backing_speed: float = 0.0) -> str | None:
        """The first bound the state breaks, or None; a fault stays (``fault``) until :meth:`reset`.
        Angles in rad, rates in rad/s; ``stopped_s``: how long the samples alone have shown a standstill
        while the filter says it moves, once that is long enough to overrule it (else 0);
        ``backing_speed``: how fast the filter has the vehicle drive backwards, m/s."""
        c = self.config
        reason = None
        if not covariance_ok:
            reason = 'covariance not finite or negative'
        elif speed > c.max_speed:
            reason = f'speed {speed:.1f} m/s past the vehicle limit {c.max_speed:g} m/s'
        elif backing_speed > c.max_reverse_speed:
            reason = f'backing up at {backing_speed:.1f} m/s, past the vehicle limit {c.max_reverse_speed:g} m/s'
        elif stopped_s > 0:
            reason = f'standing {stopped_s:.0f} s by the samples while the filter moves at {speed:.1f} m/s'
        elif mount_shift > math.radians(c.max_mount_shift_deg):
            reason = f"mount turned {math.degrees(mount_shift):.1f} deg, past {c.max_mount_shift_deg:g} deg"
        elif gyro_bias_shift > math.radians(c.max_gyro_bias_shift_dps):
            reason = (f'gyro bias moved {math.degrees(gyro_bias_shift):.2f} deg/s from the still start, past '
                      f'{c.max_gyro_bias_shift_dps:g} deg/s')
        elif len(self._nis) >= c.nis_window and self.mean_nis > c.max_mean_nis:
            reason = f'innovations {self.mean_nis:.1f} times their covariance over {c.nis_window} updates'
        if reason is not None:
            self.fault = self.last_fault = reason
        return reason
