"""The strapdown filter's measurement models: what each update observes, as (innovation, H, R).

Each function takes the nominal state it needs and returns the innovation (measured minus predicted),
its Jacobian H over the error state (:mod:`imu_velocity.error_state`) and its covariance R; the filter
gates and applies them (:func:`imu_velocity.filter_core.correct`). Compiled (numba), as the filter's
per-sample path that calls them; ``.py_func`` is each one's reference. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .config import NhcConfig

__all__ = ['forward_speed', 'frame_velocities', 'nhc_measurement', 'non_holonomic', 'skew_matrix', 'vehicle_velocity', 'zero_rate',
           'zero_velocity']

N_ERR = 19
_V, _TH, _BG, _M, _L = 3, 6, 12, 15, 18


@njit(cache=True)
def zero_velocity(v: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Standing: the odom-frame velocity is zero, to ``sigma`` (m/s)."""
    h = np.zeros((3, N_ERR))
    r = np.zeros((3, 3))
    innovation = np.empty(3)
    for i in range(3):
        h[i, _V + i] = 1.0
        r[i, i] = sigma**2
        innovation[i] = -v[i]
    return innovation, h, r


@njit(cache=True)
def zero_rate(gyro: np.ndarray, bg: np.ndarray, sample_var: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Standing: the gyro reads its bias, to its per-sample variance."""
    h = np.zeros((3, N_ERR))
    r = np.zeros((3, 3))
    innovation = np.empty(3)
    for i in range(3):
        h[i, _BG + i] = 1.0
        r[i, i] = sample_var[i]
        innovation[i] = gyro[i] - bg[i]
    return innovation, h, r


@njit(cache=True)
def frame_velocities(r: np.ndarray, v: np.ndarray, c_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The odom-frame velocity in the sensor frame (u = R^T v) and in the vehicle frame (C_m u), m/s."""
    u = np.empty(3)
    w = np.empty(3)
    for i in range(3):
        u[i] = r[0, i] * v[0] + r[1, i] * v[1] + r[2, i] * v[2]
    for i in range(3):
        w[i] = c_m[i, 0] * u[0] + c_m[i, 1] * u[1] + c_m[i, 2] * u[2]
    return u, w


@njit(cache=True)
def vehicle_velocity(r: np.ndarray, v: np.ndarray, c_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle-frame velocity (x forward) and its Jacobian over the error state (3 x N_ERR):
    w = C_m R^T v; dw = C_m R^T dv + C_m skew(u) dtheta - skew(w) dmount, with u = R^T v."""
    u, w = frame_velocities(r, v, c_m)
    h = np.zeros((3, N_ERR))
    su = skew_matrix(u)
    sw = skew_matrix(w)
    for i in range(3):
        for j in range(3):
            h[i, _V + j] = c_m[i, 0] * r[j, 0] + c_m[i, 1] * r[j, 1] + c_m[i, 2] * r[j, 2]
            h[i, _TH + j] = c_m[i, 0] * su[0, j] + c_m[i, 1] * su[1, j] + c_m[i, 2] * su[2, j]
            h[i, _M + j] = -sw[i, j]
    return w, h


@njit(cache=True)
def skew_matrix(x: np.ndarray) -> np.ndarray:
    out = np.zeros((3, 3))
    out[0, 1], out[0, 2] = -x[2], x[1]
    out[1, 0], out[1, 2] = x[2], -x[0]
    out[2, 0], out[2, 1] = -x[1], x[0]
    return out


@njit(cache=True)
def nhc_measurement(r: np.ndarray, v: np.ndarray, c_m: np.ndarray, lever: float, mean_body_velocity: np.ndarray,
                    yaw_rate: float, lateral_sigma: float, vertical_sigma: float,
                    level_tilt_sigma_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A car does not slide sideways or fly: the mean vehicle-frame (lateral, vertical) velocity over the
    last period is zero, but for the sensor's slide at yaw rate x lever arm ahead of the rear axle; with
    ``level_tilt_sigma_deg`` > 0, also a loose prior that the vehicle stays as level as it stood at the start."""
    _, body = vehicle_velocity(r, v, c_m)
    m = 4 if level_tilt_sigma_deg > 0 else 2
    h = np.zeros((m, N_ERR))
    h[0:2, :] = body[1:3, :]
    h[0, _L] = -yaw_rate
    cov = np.zeros((m, m))
    cov[0, 0] = lateral_sigma**2
    cov[1, 1] = vertical_sigma**2
    innovation = np.empty(m)
    innovation[0] = -(mean_body_velocity[0] - yaw_rate * lever)
    innovation[1] = -(mean_body_velocity[1] - 0.0)
    if m == 4:
        # it keeps the gyro's slow tilt drift from turning into forward acceleration
        up = c_m[2, :]
        s_up = skew_matrix(up)
        for i in range(2):
            z_vehicle = r[i, 0] * up[0] + r[i, 1] * up[1] + r[i, 2] * up[2]
            for j in range(3):
                h[2 + i, _TH + j] = -(r[i, 0] * s_up[0, j] + r[i, 1] * s_up[1, j] + r[i, 2] * s_up[2, j])
            innovation[2 + i] = -z_vehicle
        sigma = math.radians(level_tilt_sigma_deg)
        cov[2, 2] = cov[3, 3] = sigma**2
    return innovation, h, cov


def non_holonomic(r: np.ndarray, v: np.ndarray, vehicle_from_sensor: np.ndarray, lever: float,
                  mean_body_velocity: np.ndarray, yaw_rate: float,
                  c: NhcConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`nhc_measurement` with the constraint's settings from ``c``."""
    return nhc_measurement(r, v, vehicle_from_sensor, float(lever), np.asarray(mean_body_velocity, dtype=float),
                           float(yaw_rate), c.lateral_sigma, c.vertical_sigma, c.level_tilt_sigma_deg)


@njit(cache=True)
def forward_speed(r: np.ndarray, v: np.ndarray, vehicle_from_sensor: np.ndarray, speed: float,
                  sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Aiding: the vehicle's measured forward speed (wheel speed, GNSS), to ``sigma`` (m/s)."""
    w, body = vehicle_velocity(r, v, vehicle_from_sensor)
    innovation = np.empty(1)
    innovation[0] = speed - w[0]
    cov = np.empty((1, 1))
    cov[0, 0] = sigma * sigma
    return innovation, body[0:1, :].copy(), cov
