"""The strapdown filter's measurement models: what each update observes, as (innovation, H, R).

Each function takes the nominal state it needs and returns the innovation (measured minus predicted),
its Jacobian H over the error state (:mod:`imu_velocity.error_state`) and its covariance R; the filter
gates and applies them (:meth:`StrapdownEstimator._correct`). ROS-free.
"""

from __future__ import annotations

import math

import numpy as np

from .config import NhcConfig
from .error_state import BG, L, M, N_ERR, TH, V
from .rotation import skew

__all__ = ['forward_speed', 'non_holonomic', 'zero_rate', 'zero_velocity']

Measurement = tuple[np.ndarray, np.ndarray, np.ndarray]
_I3 = np.eye(3)


def zero_velocity(v: np.ndarray, sigma: float) -> Measurement:
    """Standing: the odom-frame velocity is zero, to ``sigma`` (m/s)."""
    h = np.zeros((3, N_ERR))
    h[:, V] = _I3
    return -v, h, _I3 * sigma**2


def zero_rate(gyro: np.ndarray, bg: np.ndarray, sample_var: np.ndarray) -> Measurement:
    """Standing: the gyro reads its bias, to its per-sample variance."""
    h = np.zeros((3, N_ERR))
    h[:, BG] = _I3
    return gyro - bg, h, np.diag(sample_var)


def non_holonomic(r: np.ndarray, v: np.ndarray, vehicle_from_sensor: np.ndarray, lever: float,
                  mean_body_velocity: np.ndarray, yaw_rate: float, c: NhcConfig) -> Measurement:
    """A car does not slide sideways or fly: the mean vehicle-frame (lateral, vertical) velocity over the
    last period is zero, but for the sensor's slide at yaw rate x lever arm ahead of the rear axle; with
    ``level_tilt_sigma_deg``, also a loose prior that the vehicle stays as level as it stood at the start."""
    c_m = vehicle_from_sensor
    _, body = _vehicle_velocity(r, v, c_m)
    h = body[1:3]
    h[0, L] = -yaw_rate
    lateral = c.lateral_sigma**2
    cov = np.diag([lateral, c.vertical_sigma**2])
    innovation = -(mean_body_velocity - np.array([yaw_rate * lever, 0.0]))
    if c.level_tilt_sigma_deg > 0:
        # it keeps the gyro's slow tilt drift from turning into forward acceleration
        up = c_m.T[:, 2]
        z_vehicle = r @ up
        h = np.vstack([h, np.zeros((2, N_ERR))])
        h[2:4, TH] = -(r @ skew(up))[0:2]
        sigma = math.radians(c.level_tilt_sigma_deg)
        cov = np.diag([lateral, c.vertical_sigma**2, sigma**2, sigma**2])
        innovation = np.concatenate([innovation, -z_vehicle[0:2]])
    return innovation, h, cov


def forward_speed(r: np.ndarray, v: np.ndarray, vehicle_from_sensor: np.ndarray, speed: float,
                  sigma: float) -> Measurement:
    """Aiding: the vehicle's measured forward speed (wheel speed, GNSS), to ``sigma`` (m/s)."""
    w, body = _vehicle_velocity(r, v, vehicle_from_sensor)
    return np.array([speed - w[0]]), body[0:1], np.array([[sigma * sigma]])


def _vehicle_velocity(r: np.ndarray, v: np.ndarray, vehicle_from_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle-frame velocity (x forward) and its Jacobian over the error state (3 x N_ERR)."""
    c_m = vehicle_from_sensor
    u = r.T @ v
    w = c_m @ u
    h = np.zeros((3, N_ERR))
    h[:, V] = c_m @ r.T
    h[:, TH] = c_m @ skew(u)
    h[:, M] = -skew(w)
    return w, h
