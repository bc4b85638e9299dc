"""Compiled per-sample math of the strapdown filter (:mod:`imu_velocity.strapdown`), numba.

Plain Python over numpy arrays, compiled with ``@njit(cache=True)``; each kernel uncompiled
(``kernel.py_func``) is its reference, and the tests hold the filter run either way to 1e-9 over whole
drives. The error-state layout is :mod:`imu_velocity.error_state`'s. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernels import rodrigues

__all__ = ['all_finite', 'apply_update', 'clip_spike', 'covariance_ok', 'innovation_distance', 'joseph_update',
           'odometry', 'propagate', 'saturation_doubt', 'vehicle_motion']


@njit(cache=True)
def _product(a: np.ndarray, b: np.ndarray, out: np.ndarray, b_transposed: bool) -> None:
    """``out`` = a b, or a b^T with ``b_transposed``."""
    rows, inner = a.shape
    cols = out.shape[1]
    for i in range(rows):
        for j in range(cols):
            acc = 0.0
            for k in range(inner):
                acc += a[i, k] * (b[j, k] if b_transposed else b[k, j])
            out[i, j] = acc


@njit(cache=True)
def _transition_rows(cov: np.ndarray, dt: float, a: np.ndarray, b: np.ndarray, d: np.ndarray,
                     new: np.ndarray) -> None:
    """``cov`` = F cov in place, for the strapdown transition F: the identity but for F[P, V] = I dt,
    F[V, TH] = ``a``, F[V, BA] = ``b``, F[TH, TH] = ``d``, F[TH, BG] = -I dt (rows 0-8 change; ``new``: 9 x n
    scratch)."""
    n = cov.shape[0]
    for i in range(3):
        for j in range(n):
            vv = cov[3 + i, j]
            new[i, j] = cov[i, j] + dt * vv
            acc = vv
            acc_th = 0.0
            for k in range(3):
                th = cov[6 + k, j]
                acc += a[i, k] * th + b[i, k] * cov[9 + k, j]
                acc_th += d[i, k] * th
            new[3 + i, j] = acc
            new[6 + i, j] = acc_th - dt * cov[12 + i, j]
    cov[0:9, :] = new


@njit(cache=True)
def _transition_columns(cov: np.ndarray, dt: float, a: np.ndarray, b: np.ndarray, d: np.ndarray,
                        new: np.ndarray) -> None:
    """``cov`` = cov F^T in place (columns 0-8 change; ``new``: n x 9 scratch)."""
    n = cov.shape[0]
    for j in range(n):
        for i in range(3):
            vv = cov[j, 3 + i]
            new[j, i] = cov[j, i] + dt * vv
            acc = vv
            acc_th = 0.0
            for k in range(3):
                th = cov[j, 6 + k]
                acc += a[i, k] * th + b[i, k] * cov[j, 9 + k]
                acc_th += d[i, k] * th
            new[j, 3 + i] = acc
            new[j, 6 + i] = acc_th - dt * cov[j, 12 + i]
    cov[:, 0:9] = new


@njit(cache=True)
def propagate(p: np.ndarray, v: np.ndarray, r: np.ndarray, ba: np.ndarray, bg: np.ndarray, mount: np.ndarray,
              cov: np.ndarray, accel: np.ndarray, gyro: np.ndarray, dt: float, gravity: float, q: np.ndarray,
              doubt: np.ndarray, accel_body: np.ndarray) -> None:
    """One strapdown step, in place: position ``p`` and velocity ``v`` (odom frame), attitude ``r``
    (world from sensor) and the error covariance ``cov`` (its diagonal grown by ``q``, and by what a
    clipped or cut sample may hide: ``doubt``, per-axis stds, accel then gyro); ``accel_body`` becomes the
    gravity-free acceleration in the vehicle frame (``mount``: vehicle from sensor)."""
    # every temporary in one allocation (each costs ~40 ns, a good part of a step)
    n = cov.shape[0]
    work = np.empty(48 + 9 * n)
    f, omega, a_world, body = work[0:3], work[3:6], work[6:9], work[9:12]
    d_rot, a, b, d = (work[12:21].reshape((3, 3)), work[21:30].reshape((3, 3)), work[30:39].reshape((3, 3)),
                      work[39:48].reshape((3, 3)))
    for i in range(3):
        f[i] = accel[i] - ba[i]
        omega[i] = gyro[i] - bg[i]
    for i in range(3):
        a_world[i] = r[i, 0] * f[0] + r[i, 1] * f[1] + r[i, 2] * f[2]
    a_world[2] -= gravity
    for i in range(3):
        p[i] += v[i] * dt + 0.5 * dt * dt * a_world[i]
        v[i] += a_world[i] * dt
    # the vehicle-frame acceleration without gravity: mount (f + r^T g_world)
    for i in range(3):
        body[i] = f[i] - r[2, i] * gravity
    for i in range(3):
        accel_body[i] = mount[i, 0] * body[0] + mount[i, 1] * body[1] + mount[i, 2] * body[2]
    rodrigues(omega[0] * dt, omega[1] * dt, omega[2] * dt, d_rot)
    # the transition's blocks, with the attitude before this step
    for i in range(3):
        # -(r skew(f)) dt, row i: skew(f) columns are (0, f2, -f1), (-f2, 0, f0), (f1, -f0, 0)
        a[i, 0] = -(r[i, 1] * f[2] - r[i, 2] * f[1]) * dt
        a[i, 1] = -(r[i, 2] * f[0] - r[i, 0] * f[2]) * dt
        a[i, 2] = -(r[i, 0] * f[1] - r[i, 1] * f[0]) * dt
        for k in range(3):
            b[i, k] = -r[i, k] * dt
            d[i, k] = d_rot[k, i]
    _transition_rows(cov, dt, a, b, d, work[48:48 + 9 * n].reshape((9, n)))
    _transition_columns(cov, dt, a, b, d, work[48:48 + 9 * n].reshape((n, 9)))
    for i in range(cov.shape[0]):
        cov[i, i] += q[i]
    if doubt[0] != 0.0 or doubt[1] != 0.0 or doubt[2] != 0.0:
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for k in range(3):
                    acc += r[i, k] * (doubt[k] * dt) ** 2 * r[j, k]
                cov[3 + i, 3 + j] += acc
    for i in range(3):
        cov[6 + i, 6 + i] += (doubt[3 + i] * dt) ** 2
    rotated = work[21:30].reshape((3, 3))  # the transition's block a, no longer needed
    _product(r, d_rot, rotated, False)
    r[:, :] = rotated


@njit(cache=True)
def _nonzero_columns(h: np.ndarray, cols: np.ndarray) -> int:
    """The columns of ``h`` with a non-zero entry, into ``cols``; how many. An update's sums skip the others:
    their terms are exactly zero, so the sums are the same."""
    m, n = h.shape
    k = 0
    for j in range(n):
        for a in range(m):
            if h[a, j] != 0.0:
                cols[k] = j
                k += 1
                break
    return k


@njit(cache=True)
def _h_times(h: np.ndarray, cols: np.ndarray, nz: int, cov: np.ndarray, transposed: bool, out: np.ndarray) -> None:
    """``out`` = h cov, or h cov^T, summed over ``h``'s non-zero columns (:func:`_nonzero_columns`)."""
    m, n = out.shape
    out[:, :] = 0.0
    for a in range(m):
        for c in range(nz):
            k = cols[c]
            hv = h[a, k]
            for j in range(n):
                out[a, j] += hv * (cov[j, k] if transposed else cov[k, j])


@njit(cache=True)
def joseph_update(cov: np.ndarray, h: np.ndarray, r: np.ndarray, gain: np.ndarray) -> None:
    """``cov`` = (I - K h) cov (I - K h)^T + K r K^T in place, for the gain ``gain`` (K, n x m). Every sum
    runs in a fixed order whatever the loops' nesting (the innermost loops are the long, contiguous ones)."""
    n, m = gain.shape
    cols = np.empty(n, dtype=np.int64)
    nz = _nonzero_columns(h, cols)
    # the temporaries in one allocation
    work = np.empty(n * n + 3 * m * n)
    h_cov, left = work[0:m * n].reshape((m, n)), work[m * n:m * n + n * n].reshape((n, n))
    k_r, gain_t = (work[m * n + n * n:2 * m * n + n * n].reshape((n, m)),
                   work[2 * m * n + n * n:3 * m * n + n * n].reshape((m, n)))
    # (I - K h) cov = cov - K (h cov)
    _h_times(h, cols, nz, cov, False, h_cov)
    left[:, :] = cov
    for i in range(n):
        for a in range(m):
            g = gain[i, a]
            for j in range(n):
                left[i, j] -= g * h_cov[a, j]
    # left (I - K h)^T = left - (left h^T) K^T
    _product(gain, r, k_r, False)
    for i in range(n):
        for a in range(m):
            acc = 0.0
            for c in range(nz):
                k = cols[c]
                acc += left[i, k] * h[a, k]
            k_r[i, a] -= acc
    for i in range(n):
        for a in range(m):
            gain_t[a, i] = gain[i, a]
    for i in range(n):
        for j in range(n):
            cov[i, j] = left[i, j]
        for a in range(m):
            c = k_r[i, a]
            for j in range(n):
                cov[i, j] += c * gain_t[a, j]


@njit(cache=True)
def _invert(a: np.ndarray, out: np.ndarray) -> bool:
    """``out`` = the inverse of the small matrix ``a`` (Gauss-Jordan, partial pivoting); False if singular."""
    m = a.shape[0]
    work = a.copy()
    for i in range(m):
        for j in range(m):
            out[i, j] = 1.0 if i == j else 0.0
    for col in range(m):
        pivot = col
        for row in range(col + 1, m):
            if abs(work[row, col]) > abs(work[pivot, col]):
                pivot = row
        if work[pivot, col] == 0.0:
            return False
        if pivot != col:
            for j in range(m):
                work[col, j], work[pivot, j] = work[pivot, j], work[col, j]
                out[col, j], out[pivot, j] = out[pivot, j], out[col, j]
        scale = 1.0 / work[col, col]
        for j in range(m):
            work[col, j] *= scale
            out[col, j] *= scale
        for row in range(m):
            if row != col:
                factor = work[row, col]
                if factor != 0.0:
                    for j in range(m):
                        work[row, j] -= factor * work[col, j]
                        out[row, j] -= factor * out[col, j]
    return True


@njit(cache=True)
def innovation_distance(cov: np.ndarray, h: np.ndarray, r: np.ndarray, innovation: np.ndarray, p_ht: np.ndarray,
                        s_inv: np.ndarray) -> float:
    """The squared Mahalanobis distance of a measurement's ``innovation`` (``h``: its Jacobian, ``r``: its
    covariance); on the way ``p_ht`` = cov h^T and ``s_inv`` = (h cov h^T + r)^-1. NaN if that is singular."""
    m, n = h.shape
    cols = np.empty(n, dtype=np.int64)
    nz = _nonzero_columns(h, cols)
    work = np.empty(m * n + m * m)
    p_ht_t, s = work[0:m * n].reshape((m, n)), work[m * n:m * n + m * m].reshape((m, m))
    _h_times(h, cols, nz, cov, True, p_ht_t)
    for i in range(n):
        for a in range(m):
            p_ht[i, a] = p_ht_t[a, i]
    for a in range(m):
        for b in range(m):
            acc = 0.0
            for c in range(nz):
                k = cols[c]
                acc += h[a, k] * p_ht[k, b]
            s[a, b] = acc
    s += r
    if not _invert(s, s_inv):
        s_inv[:, :] = np.nan
        return np.nan
    d2 = 0.0
    for b in range(m):
        acc = 0.0
        for a in range(m):
            acc += innovation[a] * s_inv[a, b]
        d2 += acc * innovation[b]
    return d2


@njit(cache=True)
def apply_update(p: np.ndarray, v: np.ndarray, att: np.ndarray, ba: np.ndarray, bg: np.ndarray, mount: np.ndarray,
                 cov: np.ndarray, h: np.ndarray, r: np.ndarray, innovation: np.ndarray, p_ht: np.ndarray,
                 s_inv: np.ndarray) -> float:
    """The EKF update with the gain p_ht s_inv (:func:`innovation_distance`), in place: the covariance (Joseph
    form) and the nominal state (position, velocity, attitude ``att`` turned by its error on the right, the
    biases, the mount turned on the left). Returns the lever arm's correction."""
    n, m = cov.shape[0], h.shape[0]
    work = np.empty(n * m + n + 18)
    gain, dx = work[0:n * m].reshape((n, m)), work[n * m:n * m + n]
    turn, turned = work[n * m + n:n * m + n + 9].reshape((3, 3)), work[n * m + n + 9:n * m + n + 18].reshape((3, 3))
    for i in range(n):
        acc_dx = 0.0
        for b in range(m):
            acc = 0.0
            for a in range(m):
                acc += p_ht[i, a] * s_inv[a, b]
            gain[i, b] = acc
            acc_dx += acc * innovation[b]
        dx[i] = acc_dx
    joseph_update(cov, h, r, gain)
    for i in range(3):
        p[i] += dx[i]
        v[i] += dx[3 + i]
        ba[i] += dx[9 + i]
        bg[i] += dx[12 + i]
    rodrigues(dx[6], dx[7], dx[8], turn)
    _product(att, turn, turned, False)
    att[:, :] = turned
    rodrigues(dx[15], dx[16], dx[17], turn)
    _product(turn, mount, turned, False)
    mount[:, :] = turned
    return dx[18]


@njit(cache=True)
def all_finite(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether every value of the two vectors is finite."""
    for x in a:
        if not math.isfinite(x):
            return False
    for x in b:
        if not math.isfinite(x):
            return False
    return True


@njit(cache=True)
def covariance_ok(cov: np.ndarray) -> bool:
    """Finite, with a non-negative diagonal (the cheap part of positive semi-definite)."""
    n, m = cov.shape
    for i in range(n):
        for j in range(m):
            if not math.isfinite(cov[i, j]):
                return False
        if i < m and cov[i, i] < 0.0:
            return False
    return True


@njit(cache=True)
def vehicle_motion(r: np.ndarray, v: np.ndarray, mount: np.ndarray, rate: np.ndarray,
                   slide_arm: float) -> tuple[np.ndarray, float, float]:
    """(vehicle-frame velocity, heading, yaw rate) of the vehicle (base_link): :func:`odometry` without its
    covariances."""
    body_from_world = np.empty((3, 3))
    _product(mount, r, body_from_world, True)
    # heading of the vehicle x axis: world_from_vehicle = body_from_world^T
    heading = math.atan2(body_from_world[0, 1], body_from_world[0, 0])
    velocity = np.empty(3)
    for i in range(3):
        velocity[i] = body_from_world[i, 0] * v[0] + body_from_world[i, 1] * v[1] + body_from_world[i, 2] * v[2]
    velocity[1] -= (mount[2, 0] * rate[0] + mount[2, 1] * rate[1] + mount[2, 2] * rate[2]) * slide_arm
    yaw_rate = r[2, 0] * rate[0] + r[2, 1] * rate[1] + r[2, 2] * rate[2]
    return velocity, heading, yaw_rate


@njit(cache=True)
def odometry(r: np.ndarray, v: np.ndarray, mount: np.ndarray, cov: np.ndarray, rate: np.ndarray, slide_arm: float,
             yaw_rate_variance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """What the filter reports of the vehicle (base_link): (pose covariance (x, y, yaw), twist covariance
    (vx, vy, vz, yaw rate), vehicle-frame velocity, heading, yaw rate). ``rate``: the bias-corrected gyro
    reading; ``slide_arm``: the lever arm the sensor's sideways slide in a turn is taken off with (0: none);
    ``yaw_rate_variance``: what the rate's noise adds to the bias's doubt."""
    velocity, heading, yaw_rate = vehicle_motion(r, v, mount, rate, slide_arm)
    body_from_world = np.empty((3, 3))
    _product(mount, r, body_from_world, True)
    twist = np.zeros((4, 4))
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                for m in range(3):
                    acc += body_from_world[i, k] * cov[3 + k, 3 + m] * body_from_world[j, m]
            twist[i, j] = acc
    twist[3, 3] = cov[14, 14] + yaw_rate_variance
    pose = np.zeros((3, 3))
    pose[0, 0], pose[0, 1], pose[1, 0], pose[1, 1] = cov[0, 0], cov[0, 1], cov[1, 0], cov[1, 1]
    pose[2, 2] = cov[8, 8] + cov[17, 17]
    pose[0, 2], pose[1, 2], pose[2, 0], pose[2, 1] = cov[0, 8], cov[1, 8], cov[0, 8], cov[1, 8]
    return pose, twist, velocity, heading, yaw_rate


@njit(cache=True)
def saturation_doubt(accel: np.ndarray, gyro: np.ndarray, accel_range: float, gyro_range: float,
                     doubt: np.ndarray) -> bool:
    """Whether a reading sits at its range (``*_range`` > 0: the sensor's, 0: unknown); per axis, ``doubt``
    (accel then gyro) becomes what a clipped reading may hide, half the range again."""
    saturated = False
    for i in range(3):
        if accel_range > 0 and abs(accel[i]) >= 0.995 * accel_range:
            doubt[i] = 0.5 * accel_range
            saturated = True
        if gyro_range > 0 and abs(gyro[i]) >= 0.995 * gyro_range:
            doubt[3 + i] = 0.5 * gyro_range
            saturated = True
    return saturated


@njit(cache=True)
def clip_spike(accel: np.ndarray, mean: np.ndarray, var: np.ndarray, sigmas: float, floor: float, armed: bool,
               mean_gain: float, var_gain: float, out: np.ndarray, removed: np.ndarray) -> bool:
    """The spike gate's step (:class:`imu_velocity.spike_gate.SpikeGate`): ``out`` = the sample, each axis
    clipped to ``mean`` ± (``sigmas`` sqrt(``var``) + ``floor``) when ``armed``, ``removed`` = what was cut;
    then the running ``mean`` and ``var`` learn the (clipped) deviation with these gains. Returns whether
    anything was cut."""
    dev = np.empty(3)
    for i in range(3):
        dev[i] = accel[i] - mean[i]
    cut = False
    if armed:
        bound = np.empty(3)
        for i in range(3):
            bound[i] = sigmas * math.sqrt(var[i]) + floor
            if abs(dev[i]) > bound[i]:
                cut = True
        if cut:
            for i in range(3):
                clipped = min(max(dev[i], -bound[i]), bound[i])
                removed[i] = dev[i] - clipped
                dev[i] = clipped
    for i in range(3):
        out[i] = mean[i] + dev[i] if cut else accel[i]
        mean[i] = mean[i] + mean_gain * dev[i]
        var[i] = var[i] + var_gain * (dev[i] * dev[i] - var[i])
    return cut
