"""What the strapdown filter returns for each sample, and what it counts. ROS-free."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .filter_core import R_CALIBRATING, R_FAULT, R_STILL, R_T

__all__ = ['Estimate', 'FilterCounters', 'estimate_row']


@dataclass
class Estimate:
    """The estimator's output for one sample, in REP-105 terms (odom → base_link)."""

    t: float
    position: np.ndarray
    heading: float
    velocity_world: np.ndarray
    velocity_body: np.ndarray
    yaw_rate: float
    accel_body: np.ndarray
    pose_covariance: np.ndarray
    """3x3 covariance of (x, y, heading)."""
    twist_covariance: np.ndarray
    """4x4 covariance of (vx, vy, vz body, yaw rate)."""
    still: bool
    calibrating: bool
    fault: str | None = None
    """why the filter is not to be trusted (:mod:`imu_velocity.health`); its covariance says so too"""


@dataclass
class FilterCounters:
    """What the filter did with its samples and updates, counted (``compare``'s report, the node's
    diagnostics)."""

    samples: int = 0
    calibrating: int = 0
    bad_values: int = 0
    nonpositive_dt: int = 0
    gaps: int = 0
    spikes_clipped: int = 0
    saturated: int = 0
    still: int = 0
    zupt_updates: int = 0
    zupt_rollbacks: int = 0
    nhc_updates: int = 0
    speed_updates: int = 0
    faults: int = 0
    reinitialisations: int = 0
    floor_updates: int = 0
    """standstills whose vibration the noise floor did not allow, taken as its new floor"""
    gated: dict[str, int] = field(default_factory=lambda: {'zupt': 0, 'zaru': 0, 'nhc': 0, 'speed': 0})

    def as_dict(self) -> dict[str, int]:
        out = {k: v for k, v in self.__dict__.items() if k != 'gated'}
        out.update({f'gated_{k}': v for k, v in self.gated.items()})
        return out


def estimate_row(e: Estimate, row: np.ndarray) -> None:
    """An estimate into a row of the filter's batched output (:mod:`imu_velocity.filter_core`'s ``R_*`` layout)."""
    row[R_T:R_STILL] = (e.t, *e.position, e.heading, *e.velocity_world, *e.velocity_body, e.yaw_rate,
                        *e.accel_body)
    row[R_STILL], row[R_CALIBRATING], row[R_FAULT] = e.still, e.calibrating, e.fault is not None

