"""The MPU-6050 as its datasheet describes it, and the thesis's Arduino logger: one seeded unit.

Every error term is a field of :class:`Mpu6050Unit`, drawn by :meth:`Mpu6050Unit.draw` from the
spread the MPU-6000/6050 Product Specification (rev. 3.4) gives for it. Datasheet limits are
worst cases; a unit's value is drawn with the limit at about three standard deviations. Terms
whose datasheet figure is a worst case over −40…85 °C (temperature drift) are scaled to the warm-up
of a board in a car cabin, and the bias wander is set to what the shared real drives show (a tilt of
one or two degrees after two minutes without a stop). :func:`measure` turns the true specific force
and rate at the sample instants into what the unit reports; :func:`logger_times` gives the
instants and the millisecond stamps the Arduino logger wrote. ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .mpu6050 import DLPF_BANDWIDTH_HZ, accel_scale, gyro_scale, to_counts
from .types import GRAVITY

__all__ = ['LoggerTiming', 'Mpu6050Unit', 'dlpf_for_rate', 'logger_times', 'measure']

MG = 1e-3 * GRAVITY
DPS = math.radians(1.0)


@dataclass(frozen=True)
class Mpu6050Unit:
    """One sensor's errors (SI units; per axis x, y, z unless said)."""

    accel_offset: np.ndarray
    """zero-g output, m/s² (datasheet: ±50 mg x/y, ±80 mg z)"""
    gyro_offset: np.ndarray
    """zero-rate output, rad/s (datasheet: ±20 °/s; a soldered unit typically a few °/s)"""
    accel_sensitivity: np.ndarray
    """relative sensitivity error (datasheet: ±3 % initial tolerance)"""
    gyro_sensitivity: np.ndarray
    """relative sensitivity error (datasheet: ±3 %)"""
    accel_cross_axis: np.ndarray
    """3×3, zero diagonal: the part of each axis's input another axis reads (datasheet: ±2 %)"""
    gyro_cross_axis: np.ndarray
    """3×3, zero diagonal (datasheet: ±2 %)"""
    accel_nonlinearity: np.ndarray
    """quadratic error at full scale, relative (datasheet: 0.5 % best-fit straight line)"""
    gyro_nonlinearity: np.ndarray
    """quadratic error at full scale, relative (datasheet: 0.2 %)"""
    accel_tempco: np.ndarray
    """zero-g drift, m/s² per °C (datasheet: ±35 mg x/y, ±60 mg z over −40…85 °C)"""
    gyro_tempco: np.ndarray
    """zero-rate drift, rad/s per °C (datasheet: ±20 °/s over −40…85 °C; typical units far less)"""
    warm_up_c: float
    """how much the board warms over the drive, °C (its own dissipation and the cabin)"""
    warm_up_tau_s: float
    """time constant of that warm-up, s"""
    accel_bias_walk: float
    """accelerometer bias instability as a random walk, m/s² per √s"""
    gyro_bias_walk: float
    """gyro bias instability as a random walk, rad/s per √s (real drives: 1–2° of tilt after two minutes)"""
    accel_noise_density: float = 400e-6 * GRAVITY
    """m/s²/√Hz (datasheet: 400 µg/√Hz)"""
    gyro_noise_density: float = 0.005 * DPS
    """rad/s/√Hz (datasheet: 0.005 °/s/√Hz)"""
    dlpf_hz: float | None = None
    """digital low-pass filter bandwidth; None: the widest of the DLPF_CFG table below half the sample
    rate (:func:`dlpf_for_rate`: 44 Hz at 100 Hz, as the thesis logger set it)"""

    @classmethod
    def draw(cls, rng: np.random.Generator) -> Mpu6050Unit:
        def cross() -> np.ndarray:
            m = rng.normal(0.0, 0.02 / 3.0, (3, 3))
            np.fill_diagonal(m, 0.0)
            return m

        return cls(
            accel_offset=rng.normal(0.0, 1.0, 3) * np.array([50.0, 50.0, 80.0]) / 3.0 * MG,
            gyro_offset=rng.normal(0.0, 2.0, 3) * DPS,
            accel_sensitivity=rng.normal(0.0, 0.01, 3),
            gyro_sensitivity=rng.normal(0.0, 0.01, 3),
            accel_cross_axis=cross(),
            gyro_cross_axis=cross(),
            accel_nonlinearity=rng.uniform(-0.005, 0.005, 3),
            gyro_nonlinearity=rng.uniform(-0.002, 0.002, 3),
            accel_tempco=rng.normal(0.0, 1.0, 3) * np.array([35.0, 35.0, 60.0]) / 125.0 / 3.0 * MG,
            gyro_tempco=rng.normal(0.0, 0.005, 3) * DPS,
            warm_up_c=float(rng.uniform(3.0, 8.0)),
            warm_up_tau_s=float(rng.uniform(300.0, 900.0)),
            accel_bias_walk=float(rng.uniform(2e-4, 6e-4)),
            gyro_bias_walk=float(rng.uniform(1.5e-5, 4e-5)),
        )

    def temperature_rise(self, t: np.ndarray) -> np.ndarray:
        """°C above the temperature at switch-on."""
        return self.warm_up_c * (1.0 - np.exp(-(t - t[0]) / self.warm_up_tau_s))


def dlpf_for_rate(rate_hz: float) -> float:
    """The DLPF bandwidth a logger sets for a sample rate: the widest of the datasheet's table that
    stays below 0.45 of the rate, so vibration does not alias into the samples (5 Hz at the least)."""
    fitting = [b for b in DLPF_BANDWIDTH_HZ if b <= 0.45 * rate_hz]
    return max(fitting) if fitting else min(DLPF_BANDWIDTH_HZ)


def _random_walk(rng: np.random.Generator, t: np.ndarray, density: float) -> np.ndarray:
    steps = rng.standard_normal((t.size, 3)) * np.sqrt(np.diff(t, prepend=t[0]))[:, None] * density
    return np.cumsum(steps, axis=0)


def _transfer(x: np.ndarray, sensitivity: np.ndarray, cross: np.ndarray, nonlinearity: np.ndarray,
              full_scale: float) -> np.ndarray:
    y = x * (1.0 + sensitivity) + x @ cross.T
    return y + nonlinearity * full_scale * (x / full_scale) ** 2


def measure(unit: Mpu6050Unit, t: np.ndarray, specific_force: np.ndarray, rate: np.ndarray,
            gyro_code: int, accel_code: int, rng: np.random.Generator,
            bandwidth_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """What the unit reports at instants ``t`` for the true specific force (m/s²) and rate (rad/s) in
    its own axes, both already through the DLPF of ``bandwidth_hz``: the transfer errors, the biases
    (offset, temperature, wander), white noise over that bandwidth, int16 quantisation and saturation at
    the range."""
    a_step, g_step = accel_scale(accel_code), gyro_scale(gyro_code)
    a_fs, g_fs = 32768 * a_step, 32768 * g_step
    warm = unit.temperature_rise(t)[:, None]
    accel = _transfer(specific_force, unit.accel_sensitivity, unit.accel_cross_axis, unit.accel_nonlinearity, a_fs)
    gyro = _transfer(rate, unit.gyro_sensitivity, unit.gyro_cross_axis, unit.gyro_nonlinearity, g_fs)
    accel = accel + unit.accel_offset + unit.accel_tempco * warm + _random_walk(rng, t, unit.accel_bias_walk)
    gyro = gyro + unit.gyro_offset + unit.gyro_tempco * warm + _random_walk(rng, t, unit.gyro_bias_walk)
    accel = accel + rng.standard_normal(accel.shape) * unit.accel_noise_density * math.sqrt(bandwidth_hz)
    gyro = gyro + rng.standard_normal(gyro.shape) * unit.gyro_noise_density * math.sqrt(bandwidth_hz)
    return to_counts(accel, a_step) * a_step, to_counts(gyro, g_step) * g_step


MILLISECOND_LOGGER_MAX_HZ = 250.0
"""above this rate the simulated logger stamps in microseconds (a millisecond clock cannot keep up)"""


@dataclass(frozen=True)
class LoggerTiming:
    """The thesis's Arduino logger reading the MPU-6050's FIFO: the sensor samples on its own clock;
    the loop reads what is waiting when it gets to it and stamps it with ``millis()``; now and then an
    SD card block write stalls the loop and the samples waiting meanwhile are read in a burst."""

    clock_error: float = 0.003
    """spread of the sensor clock against the Arduino's (datasheet: ±1 % over temperature)"""
    read_latency_s: float = 0.003
    """the loop reaches a waiting sample within this"""
    stall_every_s: float = 5.0
    """mean time between card writes that stall the loop"""
    stall_s: tuple[float, float] = (0.015, 0.04)
    """how long a stall lasts"""
    burst_spacing_s: float = 0.001
    """after a stall, one waiting sample is read per millisecond"""


def logger_times(duration_s: float, rate_hz: float, rng: np.random.Generator,
                 timing: LoggerTiming = LoggerTiming()) -> tuple[np.ndarray, np.ndarray]:
    """(true sample instants, stamps as written: whole milliseconds of the Arduino's clock since the
    first sample, strictly increasing), both in s."""
    period = (1.0 + rng.normal(0.0, timing.clock_error)) / rate_hz
    n = int(duration_s / period) + 1
    t = np.arange(n) * period
    read = t + rng.uniform(0.0, timing.read_latency_s, n)
    stalls = np.cumsum(rng.exponential(timing.stall_every_s, int(duration_s / timing.stall_every_s) + 10))
    for start in stalls[stalls < duration_s]:
        end = start + rng.uniform(*timing.stall_s)
        waiting = np.flatnonzero((read >= start) & (read < end))
        read[waiting] = end + timing.burst_spacing_s * np.arange(waiting.size)
    # the Arduino stamps in milliseconds; a logger fast enough for a higher rate has a finer clock
    ticks = 1000.0 if rate_hz <= MILLISECOND_LOGGER_MAX_HZ else 1e6
    stamps = np.floor((read - read[0]) * ticks)
    # strictly increasing, a tick at the least: s[k] = max(s[k], s[k-1] + 1), as a running maximum
    step = np.arange(n)
    stamps = np.maximum.accumulate(stamps - step) + step
    return t, stamps / ticks
