"""The strapdown filter's error state: its layout, its prior, and what the smoother shares of it.

The 19 error states are ``[dp, dv, dtheta, dba, dbg, dmount, dlever]``: position and velocity (odom
frame), attitude (sensor frame), accelerometer and gyro biases, the sensor's mounting rotation in the
vehicle, and its distance ahead of the rear axle. Pure functions of the nominal state: the filter
(:mod:`imu_velocity.strapdown`) and the tests call them alike. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np

from numba import njit

from .config import EstimatorConfig
from .filter_layout import MOVING_START_GYRO_BIAS_SIGMA
from .measurements import skew_matrix, vehicle_velocity
from .rotation import skew

__all__ = ['BA', 'BG', 'L', 'M', 'N_ERR', 'P', 'SHARED_SIZE', 'SHARED_TIME_REVERSAL', 'TH', 'V',
           'initial_covariance', 'rotation_angle', 'shared_covariance', 'shared_state']

P, V, TH, BA, BG, M = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15), slice(15, 18)
L = 18
N_ERR = 19
_I3 = np.eye(3)

SHARED_SIZE = 15
SHARED_TIME_REVERSAL = np.array([-1.0, -1.0, -1.0, 1.0, 1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0, 1.0, 1.0, 1.0, 1.0])
"""Signs of the shared state in a pass over the time-reversed recording: velocity and rates
change sign; gravity, the accelerometer bias, the mount and the lever arm do not."""


def initial_covariance(config: EstimatorConfig, still: bool, gyro_var: np.ndarray, samples: int,
                       accel_mean: np.ndarray, sensor_to_world: np.ndarray) -> np.ndarray:
    """The prior of a filter starting from a still stretch (``still``) or from one sample."""
    c = config
    p0 = np.zeros(N_ERR)
    p0[P] = 1e-6
    # a still start knows its speed; a given initial speed is known roughly; otherwise nothing is known
    p0[V] = 1e-4 if still else (0.5**2 if c.initial_speed > 0 else 10.0**2)
    p0[6:8] = math.radians(0.5) ** 2 if still else math.radians(3.0) ** 2
    p0[8] = 1e-6
    p0[BA] = 0.05**2 if still else 0.2**2
    p0[11] = 0.02**2 if still else 0.2**2
    if still:
        p0[BG] = gyro_var / max(samples, 1) + math.radians(0.01) ** 2
    else:
        p0[BG] = MOVING_START_GYRO_BIAS_SIGMA**2
    tilt = c.nhc.mount_tilt_sigma_deg
    p0[M] = np.radians([tilt, tilt, 10.0 if c.nhc.estimate_mount_yaw else 0.0]) ** 2
    p0[L] = c.nhc.lever_arm_sigma_m**2
    cov = np.diag(p0)
    if still and c.calibration.enabled:
        _add_tilt_or_bias(cov, accel_mean, c.noise.accel_bias_sigma, sensor_to_world)
    return cov


def _add_tilt_or_bias(cov: np.ndarray, accel_mean: np.ndarray, sigma: float, sensor_to_world: np.ndarray) -> None:
    """A still sensor reads gravity plus the accelerometer bias: the part of the bias across gravity
    passes for tilt. Start from tilt alone, with the bias's doubt shared by tilt, bias and mount
    (fully correlated: only their sum was measured), so driving can tell them apart."""
    up = accel_mean / np.linalg.norm(accel_mean)
    across = sigma**2 * (_I3 - np.outer(up, up))
    # a bias db shifts the reading as a tilt dtheta with skew(f) dtheta = -db would
    j = -np.linalg.pinv(skew(accel_mean))
    tilt = j @ across @ j.T
    mount = sensor_to_world @ j
    cov[BA, BA] += across
    cov[TH, TH] += tilt
    cov[TH, BA] += j @ across
    cov[BA, TH] += (j @ across).T
    cov[M, M] += mount @ across @ mount.T
    cov[M, BA] += mount @ across
    cov[BA, M] += (mount @ across).T
    cov[M, TH] += mount @ across @ j.T
    cov[TH, M] += (mount @ across @ j.T).T


@njit(cache=True)
def shared_state(r: np.ndarray, v: np.ndarray, mount: np.ndarray, ba: np.ndarray,
                 bg: np.ndarray, lever: float) -> tuple[np.ndarray, np.ndarray]:
    """What a forward and a time-reversed pass over one recording can be combined on, and its derivative
    by the error state: vehicle-frame velocity (3), the gravity direction's x and y in the sensor frame,
    the accelerometer bias (3), the gyro bias (3), the sensor's mount in the vehicle (3) and its lever arm
    (what both passes learn of one sensor in one car). Position and heading are left out: the two passes
    start from different places. Compiled (numba), as the filter's batch loop computes it."""
    w, body = vehicle_velocity(r, v, mount)
    q = np.empty(SHARED_SIZE)
    j = np.zeros((SHARED_SIZE, N_ERR))
    g = r[2, :]  # r^T (0, 0, 1)
    q[0:3] = w
    q[3], q[4] = g[0], g[1]
    q[5:8] = ba
    q[8:11] = bg
    j[0:3, 3:6] = body[:, 3:6]
    j[0:3, 6:9] = body[:, 6:9]
    j[0:3, 15:18] = body[:, 15:18]
    sg = skew_matrix(g)
    j[3:5, 6:9] = sg[0:2, :]
    for i in range(3):
        j[5 + i, 9 + i] = 1.0
        j[8 + i, 12 + i] = 1.0
    # the mount's roll and pitch as the axis-angle vector's sin-scaled form, vee((C - C^T) / 2); under
    # C <- (I + [e]) C it moves by (tr(C) I - C) e / 2. Its yaw as an angle, atan2 of that form's z and of
    # (C00 + C11) / 2: the sine's slope vanishes at a quarter turn (a board fitted sideways), and two passes that
    # differ by a few degrees there looked a whole radian apart with no doubt about it
    q[11] = 0.5 * (mount[2, 1] - mount[1, 2])
    q[12] = 0.5 * (mount[0, 2] - mount[2, 0])
    sin_yaw = 0.5 * (mount[1, 0] - mount[0, 1])
    cos_yaw = 0.5 * (mount[0, 0] + mount[1, 1])
    q[13] = math.atan2(sin_yaw, cos_yaw)
    trace = mount[0, 0] + mount[1, 1] + mount[2, 2]
    for i in range(2):
        for k in range(3):
            j[11 + i, 15 + k] = 0.5 * ((trace if i == k else 0.0) - mount[i, k])
    norm2 = max(sin_yaw * sin_yaw + cos_yaw * cos_yaw, 1e-12)
    d_sin = (-0.5 * mount[2, 0], -0.5 * mount[2, 1], 0.5 * (mount[0, 0] + mount[1, 1]))
    d_cos = (-0.5 * mount[2, 1], 0.5 * mount[2, 0], 0.5 * (mount[0, 1] - mount[1, 0]))
    for k in range(3):
        j[13, 15 + k] = (cos_yaw * d_sin[k] - sin_yaw * d_cos[k]) / norm2
    q[14] = lever
    j[14, 18] = 1.0
    return q, j


@njit(cache=True)
def shared_covariance(j: np.ndarray, cov: np.ndarray, out: np.ndarray) -> None:
    """``out`` = j cov j^T."""
    m, n = j.shape
    jc = np.zeros((m, n))
    for a in range(m):
        for k in range(n):
            if j[a, k] != 0.0:
                for b in range(n):
                    jc[a, b] += j[a, k] * cov[k, b]
    for a in range(m):
        for b in range(m):
            acc = 0.0
            for k in range(n):
                acc += jc[a, k] * j[b, k]
            out[a, b] = acc


def rotation_angle(r: np.ndarray) -> float:
    """Angle of a rotation matrix, rad."""
    return math.acos(min(1.0, max(-1.0, (float(np.trace(r)) - 1.0) / 2.0)))
