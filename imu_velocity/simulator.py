"""Seeded simulator of the thesis's 16 test cases (brief: straight/curve × asphalt/dirt × slow/fast × range).

Each case is a 500–800 m route driven from standstill to standstill by a
car with a jerk-limited speed profile; the IMU sits level at the vehicle's
reference point, axes x forward / y left / z up. The simulated MPU-6050 adds
road vibration (and potholes on dirt), a constant bias per axis, white noise
at the datasheet density over the DLPF bandwidth, int16 quantisation and
saturation at the chosen range, with the logger's irregular sample times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.signal import butter, sosfilt

from .mpu6050 import accel_range, accel_scale, gyro_range, gyro_scale
from .types import GRAVITY, GroundTruth, ImuSeries

__all__ = ['CASES', 'Scenario', 'scenario', 'simulate']

_SHAPES = ('straight', 'straight', 'curve', 'curve', 'straight', 'straight', 'curve', 'curve')
_SURFACES = ('asphalt',) * 4 + ('dirt',) * 4
_SPEEDS = ('slow', 'fast') * 4


@dataclass(frozen=True)
class Scenario:
    case: int
    shape: str
    surface: str
    speed: str
    range: str
    route_m: float
    max_speed_mps: float

    @property
    def name(self) -> str:
        return f'case{self.case:02d}_{self.shape}_{self.surface}_{self.speed}_{self.range}'

    @property
    def range_codes(self) -> tuple[int, int]:
        """(gyro FS_SEL, accel AFS_SEL): low = ±250 °/s, ±2 g; high = ±2000 °/s, ±16 g."""
        return (0, 0) if self.range == 'low' else (3, 3)

    @property
    def file_stem(self) -> str:
        """The thesis logger's file name: G{g}A{a}R{route}."""
        g, a = self.range_codes
        return f'G{g}A{a}R{(self.case - 1) % 8}'


def scenario(case: int) -> Scenario:
    if not 1 <= case <= 16:
        raise ValueError(f'case must be 1..16, got {case}')
    i = (case - 1) % 8
    rng = np.random.default_rng(1000 + i)
    route = 556.0 if i == 1 else float(np.round(rng.uniform(500.0, 800.0)))
    fast = _SPEEDS[i] == 'fast'
    vmax = float(rng.uniform(11.0, 13.5)) if fast else float(rng.uniform(5.0, 6.0))
    return Scenario(case, _SHAPES[i], _SURFACES[i], _SPEEDS[i], 'low' if case <= 8 else 'high', route, vmax)


CASES = tuple(scenario(c) for c in range(1, 17))

_FINE_HZ = 1000.0
_STILL_START_S = 5.0
_STILL_END_S = 3.0


def _speed_profile(route_m: float, vmax: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Fine-grid (t, v): still, raised-cosine acceleration, cruise with slow variation, braking, still."""
    dt = 1.0 / _FINE_HZ
    accel_peak = 2.4 if vmax < 8 else 3.0
    t_acc = 2.0 * vmax / accel_peak
    t_brake = 2.0 * vmax / 3.2
    brake_dist = vmax * t_brake / 2.0
    phase = rng.uniform(0, 2 * math.pi)
    v = [0.0] * int(_STILL_START_S * _FINE_HZ)
    # acceleration
    ta = np.arange(0, t_acc, dt)
    v += list(vmax * (ta / t_acc - np.sin(2 * math.pi * ta / t_acc) / (2 * math.pi)))
    s = float(np.sum(v) * dt)
    k = 0
    # cruise until only the braking distance is left
    while s < route_m - brake_dist:
        vk = vmax * (1.0 + 0.06 * math.sin(2 * math.pi * k * dt / 17.0 + phase) * min(k * dt / 5.0, 1.0))
        v.append(vk)
        s += vk * dt
        k += 1
    v_brake_start = v[-1]
    tb = np.arange(0, t_brake, dt)
    v += list(v_brake_start * (1 - (tb / t_brake - np.sin(2 * math.pi * tb / t_brake) / (2 * math.pi))))
    v += [0.0] * int(_STILL_END_S * _FINE_HZ)
    v_arr = np.maximum(np.array(v), 0.0)
    # scale so the route length is exact
    t = np.arange(v_arr.size) * dt
    v_arr *= route_m / np.trapezoid(v_arr, t)
    return t, v_arr


def _curvature(s: np.ndarray, sc: Scenario) -> np.ndarray:
    """A 90° left curve (radius 45 m, 20 m clothoids) centred on the route, for curve cases."""
    if sc.shape == 'straight':
        return np.zeros_like(s)
    radius, ramp = 45.0, 20.0
    arc = radius * math.pi / 2 - ramp  # length at full curvature so the total turn is 90°
    start = sc.route_m / 2 - (arc / 2 + ramp)
    k0 = 1.0 / radius
    kappa = np.zeros_like(s)
    u = s - start
    kappa = np.where((u >= 0) & (u < ramp), k0 * u / ramp, kappa)
    kappa = np.where((u >= ramp) & (u < ramp + arc), k0, kappa)
    kappa = np.where((u >= ramp + arc) & (u < 2 * ramp + arc), k0 * (2 * ramp + arc - u) / ramp, kappa)
    return kappa


def _band_noise(rng: np.random.Generator, n: int, rate: float, low: float, high: float,
                order: int = 2) -> np.ndarray:
    sos = butter(order, [low, min(high, 0.45 * rate)], btype='band', fs=rate, output='sos')
    x = sosfilt(sos, rng.standard_normal((n, 3)), axis=0)
    return x / max(np.std(x), 1e-12)


def simulate(sc: Scenario | int, rate_hz: float = 100.0, seed: int = 1,
             ideal: bool = False) -> tuple[ImuSeries, GroundTruth]:
    """The IMU recording and ground truth of one case; the same (case, rate, seed) gives the same data.

    ``ideal`` leaves out vibration, potholes and every sensor error: the exact kinematics.
    """
    if isinstance(sc, int):
        sc = scenario(sc)
    rng = np.random.default_rng([seed, sc.case])
    t_f, v_f = _speed_profile(sc.route_m, sc.max_speed_mps, rng)
    s_f = cumulative_trapezoid(v_f, t_f, initial=0)
    kappa_f = _curvature(s_f, sc)
    yaw_rate_f = v_f * kappa_f
    yaw_f = cumulative_trapezoid(yaw_rate_f, t_f, initial=0)
    x_f = cumulative_trapezoid(v_f * np.cos(yaw_f), t_f, initial=0)
    y_f = cumulative_trapezoid(v_f * np.sin(yaw_f), t_f, initial=0)
    a_long_f = np.gradient(v_f, t_f)

    # the logger's irregular timing: nominal period ± 20 %
    period = 1.0 / rate_hz
    n = int(t_f[-1] / period)
    t = np.arange(n) * period + rng.uniform(-0.2, 0.2, n) * period
    t[0] = 0.0
    t = np.clip(t, 0, t_f[-1])
    t = np.maximum.accumulate(t + np.arange(n) * 1e-9)

    v = np.interp(t, t_f, v_f)
    moving = np.clip(v / 2.0, 0.0, 1.0)
    accel = np.stack([np.interp(t, t_f, a_long_f), v * np.interp(t, t_f, yaw_rate_f),
                      np.full(n, GRAVITY)], axis=1)
    gyro = np.stack([np.zeros(n), np.zeros(n), np.interp(t, t_f, yaw_rate_f)], axis=1)

    # road and engine vibration, larger when moving and much larger on dirt. The body rocks
    # (small roll/pitch/yaw oscillations): the gyro sees their rates and the accelerometer the
    # gravity they tilt in, as a real sensor would; the mount also bounces (zero-mean linear
    # vibration, mostly vertical).
    if ideal:
        return _series(sc, t, accel, gyro, t_f, x_f, y_f, v_f, yaw_f)
    dirt = sc.surface == 'dirt'
    rock = np.radians([0.15, 0.2, 0.05]) * (3.0 if dirt else 1.0)  # body roll/pitch/yaw at 0.5-3 Hz
    bounce = np.array([0.10, 0.08, 0.30]) * (2.5 if dirt else 1.0)
    engine = 0.05
    # rocking made on the fine grid, so the rate the gyro samples is the true derivative
    moving_f = np.clip(v_f / 2.0, 0.0, 1.0)
    angles_f = _band_noise(rng, t_f.size, _FINE_HZ, 0.5, 3.0, order=4) * (rock * moving_f[:, None])
    # the sensor's DLPF (44 Hz) before sampling: no rate content above it aliases into the samples
    dlpf = butter(4, 44.0, fs=_FINE_HZ, output='sos')
    rates_f = sosfilt(dlpf, np.gradient(angles_f, t_f, axis=0), axis=0)
    angles = np.stack([np.interp(t, t_f, angles_f[:, k]) for k in range(3)], axis=1)
    gyro += np.stack([np.interp(t, t_f, rates_f[:, k]) for k in range(3)], axis=1)
    roll, pitch = angles[:, 0], angles[:, 1]
    ax, ay, az = accel[:, 0].copy(), accel[:, 1].copy(), accel[:, 2].copy()
    accel[:, 0] = ax - pitch * az
    accel[:, 1] = ay + roll * az
    accel[:, 2] = az + pitch * ax - roll * ay
    accel += _band_noise(rng, n, rate_hz, 2.0, 30.0) * (bounce * moving[:, None] + engine)
    if dirt:  # potholes and bumps: short, mostly vertical, symmetric kicks every 30–90 m
        s = np.interp(t, t_f, s_f)
        marks = np.cumsum(rng.uniform(30.0, 90.0, 40))
        for mark in marks[marks < sc.route_m - 20]:
            k = int(np.searchsorted(s, mark))
            width = max(int(0.08 * rate_hz), 3)
            if k + 2 * width >= n:
                break
            shape = np.sin(np.linspace(0, 2 * math.pi, 2 * width))
            amp = rng.uniform(1.0, 2.5) * GRAVITY
            accel[k:k + 2 * width, 2] += amp * shape
            accel[k:k + 2 * width, 0] += 0.3 * amp * shape
            # the pitch kick: a rate pulse whose angle returns to zero
            gyro[k:k + 2 * width, 1] += np.radians(rng.uniform(10.0, 30.0)) * shape

    # the sensor: bias, white noise over the DLPF bandwidth, quantisation, saturation
    g_code, a_code = sc.range_codes
    bandwidth = 44.0
    accel += rng.normal(0.0, 0.05, 3)
    gyro += np.radians(rng.normal(0.0, 0.3, 3))
    accel += rng.standard_normal((n, 3)) * 400e-6 * GRAVITY * math.sqrt(bandwidth)
    gyro += rng.standard_normal((n, 3)) * math.radians(0.005) * math.sqrt(bandwidth)
    a_step, g_step = accel_scale(a_code), gyro_scale(g_code)
    accel = np.clip(np.round(accel / a_step), -32768, 32767) * a_step
    gyro = np.clip(np.round(gyro / g_step), -32768, 32767) * g_step

    return _series(sc, t, accel, gyro, t_f, x_f, y_f, v_f, yaw_f)


def _series(sc: Scenario, t, accel, gyro, t_f, x_f, y_f, v_f, yaw_f) -> tuple[ImuSeries, GroundTruth]:
    g_code, a_code = sc.range_codes
    imu = ImuSeries(t, accel, gyro, frame_id='imu_link', source=sc.name,
                    accel_range=accel_range(a_code), gyro_range=gyro_range(g_code))
    tt = np.arange(0.0, t[-1], 0.1)
    truth = GroundTruth(tt, np.stack([np.interp(tt, t_f, x_f), np.interp(tt, t_f, y_f)], axis=1),
                        np.interp(tt, t_f, v_f), np.interp(tt, t_f, yaw_f))
    return imu, truth
