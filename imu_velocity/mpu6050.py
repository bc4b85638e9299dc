"""MPU-6050 register logic: configuration, burst/FIFO decoding and scaling to SI units.

The bus is anything with the three smbus2 calls used here
(:class:`I2cBus`): ``smbus2.SMBus`` on a robot, the register-level
emulator in tests.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from .errors import DeviceError
from .types import GRAVITY, ImuSeries

__all__ = [
    'MAX_SAMPLE_RATE_HZ',
    'pinned_range',
    'with_pinned_ranges',
    'ACCEL_LSB_PER_G',
    'GYRO_LSB_PER_DPS',
    'I2cBus',
    'Mpu6050',
    'NoiseModel',
    'RawSample',
    'Reg',
    'accel_scale',
    'decode_burst',
    'gyro_scale',
    'to_counts',
]

MAX_SAMPLE_RATE_HZ = 8000.0
"""the highest sample rate (the gyro's, with the DLPF off; the accelerometer updates at 1 kHz)"""


class Reg:
    SMPLRT_DIV = 0x19
    CONFIG = 0x1A
    GYRO_CONFIG = 0x1B
    ACCEL_CONFIG = 0x1C
    FIFO_EN = 0x23
    INT_ENABLE = 0x38
    INT_STATUS = 0x3A
    ACCEL_XOUT_H = 0x3B
    TEMP_OUT_H = 0x41
    GYRO_XOUT_H = 0x43
    USER_CTRL = 0x6A
    PWR_MGMT_1 = 0x6B
    FIFO_COUNT_H = 0x72
    FIFO_R_W = 0x74
    WHO_AM_I = 0x75


WHO_AM_I_VALUE = 0x68
GYRO_LSB_PER_DPS = (131.0, 65.5, 32.8, 16.4)
ACCEL_LSB_PER_G = (16384.0, 8192.0, 4096.0, 2048.0)
GYRO_RANGE_DPS = (250.0, 500.0, 1000.0, 2000.0)
ACCEL_RANGE_G = (2.0, 4.0, 8.0, 16.0)
FIFO_ACCEL_GYRO = 0x78  # XG, YG, ZG and ACCEL into the FIFO: 12-byte packets
USER_CTRL_FIFO_EN = 0x40
USER_CTRL_FIFO_RESET = 0x04
CLOCK_PLL_XGYRO = 0x01
BURST_LENGTH = 14


def gyro_scale(code: int) -> float:
    """rad/s per LSB for FS_SEL ``code``."""
    return math.radians(1.0) / GYRO_LSB_PER_DPS[code]


def accel_scale(code: int) -> float:
    """m/s^2 per LSB for AFS_SEL ``code``."""
    return GRAVITY / ACCEL_LSB_PER_G[code]


def gyro_range(code: int) -> float:
    return math.radians(GYRO_RANGE_DPS[code])


def to_counts(values: np.ndarray, scale: float) -> np.ndarray:
    """SI readings as the sensor's signed 16-bit counts of ``scale`` each: rounded, clipped at the ends."""
    return np.clip(np.round(np.asarray(values) / scale), -32768, 32767)


def accel_range(code: int) -> float:
    return ACCEL_RANGE_G[code] * GRAVITY


PINNED_TOLERANCE = 1e-3
"""a reading within this fraction of a full scale sits at it (int16 ends: +32767 and -32768 LSB)"""
MIN_PINNED = 3


def with_pinned_ranges(series: ImuSeries) -> ImuSeries:
    """``series`` with the full-scale ranges it does not state but its pinned readings show
    (:func:`pinned_range` over the MPU-6050's four ranges of each sensor), said in ``skipped``: the
    estimator then treats those readings as saturated, as it does a thesis log's."""
    found = {}
    notes = series.skipped
    for field, values, ranges, unit, shown in (
            ('accel_range', series.accel, [accel_range(c) for c in range(4)], 'g', lambda r: r / GRAVITY),
            ('gyro_range', series.gyro, [gyro_range(c) for c in range(4)], 'deg/s', math.degrees)):
        if getattr(series, field) is not None:
            continue
        full_scale, pinned = pinned_range(values, ranges)
        if full_scale is not None:
            found[field] = full_scale
            notes += (f'{pinned} {field.split("_")[0]} readings pinned at +-{shown(full_scale):g} {unit} (a full '
                      'scale of the MPU-6050): taken as saturated',)
    return replace(series, skipped=notes, **found) if found else series


def pinned_range(values: np.ndarray, ranges: Sequence[float]) -> tuple[float | None, int]:
    """The full-scale range that readings ``values`` (any shape, SI units) are pinned at — the smallest
    of ``ranges`` that at least :data:`MIN_PINNED` readings reach and none exceeds — and how many sit
    there; (None, 0) when there is none. A recording that does not say its range shows it this way."""
    # maxima and comparisons, not |values| (an hour at 1 kHz: a copy of (N, 3) readings is 86 MB)
    peak = max(float(np.max(values)), -float(np.min(values))) if np.size(values) else 0.0
    for r in sorted(ranges):
        if peak > r * (1.0 + PINNED_TOLERANCE):
            continue
        edge = r * (1.0 - PINNED_TOLERANCE)
        pinned = int(np.count_nonzero(values >= edge)) + int(np.count_nonzero(values <= -edge))
        return (r, pinned) if pinned >= MIN_PINNED else (None, 0)
    return None, 0


@dataclass(frozen=True)
class RawSample:
    accel: tuple[int, int, int]
    gyro: tuple[int, int, int]
    temperature: int | None = None


def decode_burst(data: bytes | list[int]) -> RawSample:
    """ACCEL_XOUT_H .. GYRO_ZOUT_L: seven big-endian int16 (accel xyz, temperature, gyro xyz)."""
    if len(data) != BURST_LENGTH:
        raise DeviceError(f'MPU-6050 burst read returned {len(data)} bytes, expected {BURST_LENGTH}')
    ax, ay, az, temp, gx, gy, gz = struct.unpack('>7h', bytes(data))
    return RawSample((ax, ay, az), (gx, gy, gz), temp)


def decode_fifo_packet(data: bytes | list[int]) -> RawSample:
    ax, ay, az, gx, gy, gz = struct.unpack('>6h', bytes(data))
    return RawSample((ax, ay, az), (gx, gy, gz), None)


def temperature_c(raw: int) -> float:
    return raw / 340.0 + 36.53


@dataclass(frozen=True)
class NoiseModel:
    """Sensor noise as densities; per-sample variances for the Imu message covariances."""

    accel_density: float = 400e-6 * GRAVITY
    """m/s^2/√Hz (datasheet: 400 µg/√Hz)."""
    gyro_density: float = math.radians(0.005)
    """rad/s/√Hz (datasheet: 0.005 °/s/√Hz)."""

    def accel_variance(self, bandwidth_hz: float, accel_code: int | None = None) -> float:
        var = self.accel_density**2 * bandwidth_hz
        if accel_code is not None:
            var += accel_scale(accel_code) ** 2 / 12.0  # quantisation
        return var

    def gyro_variance(self, bandwidth_hz: float, gyro_code: int | None = None) -> float:
        var = self.gyro_density**2 * bandwidth_hz
        if gyro_code is not None:
            var += gyro_scale(gyro_code) ** 2 / 12.0
        return var


DLPF_BANDWIDTH_HZ = (260.0, 184.0, 94.0, 44.0, 21.0, 10.0, 5.0)
"""Accelerometer bandwidth per DLPF_CFG (datasheet table)."""


class I2cBus(Protocol):
    def read_byte_data(self, i2c_addr: int, register: int) -> int: ...

    def write_byte_data(self, i2c_addr: int, register: int, value: int) -> None: ...

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int) -> list[int]: ...


class Mpu6050:
    """One MPU-6050 on a bus. Methods raise OSError from the bus as is, DeviceError on a wrong device."""

    def __init__(self, bus: I2cBus, address: int = 0x68) -> None:
        if address not in (0x68, 0x69):
            raise DeviceError(f'MPU-6050 address must be 0x68 or 0x69, got {address:#04x}')
        self.bus = bus
        self.address = address
        self.gyro_code = 0
        self.accel_code = 0
        self.dlpf_cfg = 0
        self.use_fifo = False

    def check_identity(self) -> None:
        who = self.bus.read_byte_data(self.address, Reg.WHO_AM_I)
        if who & 0x7E != WHO_AM_I_VALUE & 0x7E:
            raise DeviceError(f'device at {self.address:#04x} answered WHO_AM_I={who:#04x}, '
                              f'expected {WHO_AM_I_VALUE:#04x} (MPU-6050)')

    def configure(self, gyro_code: int, accel_code: int, dlpf_cfg: int, sample_rate_hz: float,
                  use_fifo: bool = False) -> float:
        """Wake, set ranges, filter and rate; returns the output rate actually set (Hz)."""
        for name, value, top in (('gyro range', gyro_code, 3), ('accel range', accel_code, 3),
                                 ('DLPF_CFG', dlpf_cfg, 6)):
            if not 0 <= value <= top:
                raise DeviceError(f'MPU-6050 {name} code must be 0..{top}, got {value}')
        self.check_identity()
        w = self.bus.write_byte_data
        w(self.address, Reg.PWR_MGMT_1, CLOCK_PLL_XGYRO)  # awake, gyro-x PLL clock
        w(self.address, Reg.CONFIG, dlpf_cfg)
        base = MAX_SAMPLE_RATE_HZ if dlpf_cfg in (0, 7) else 1000.0
        divider = int(min(max(round(base / sample_rate_hz) - 1, 0), 255))
        w(self.address, Reg.SMPLRT_DIV, divider)
        w(self.address, Reg.GYRO_CONFIG, gyro_code << 3)
        w(self.address, Reg.ACCEL_CONFIG, accel_code << 3)
        self.gyro_code, self.accel_code, self.dlpf_cfg = gyro_code, accel_code, dlpf_cfg
        self.use_fifo = use_fifo
        if use_fifo:
            w(self.address, Reg.USER_CTRL, USER_CTRL_FIFO_RESET)
            w(self.address, Reg.FIFO_EN, FIFO_ACCEL_GYRO)
            w(self.address, Reg.USER_CTRL, USER_CTRL_FIFO_EN)
        else:
            w(self.address, Reg.FIFO_EN, 0)
        # the accelerometer updates at 1 kHz at most, so that caps the useful output rate
        return min(base / (divider + 1), 1000.0)

    @property
    def bandwidth_hz(self) -> float:
        return DLPF_BANDWIDTH_HZ[self.dlpf_cfg] if self.dlpf_cfg < 7 else 260.0

    def read_raw(self) -> RawSample:
        """One sample from a single 14-byte burst, so accel, temperature and gyro never tear."""
        return decode_burst(self.bus.read_i2c_block_data(self.address, Reg.ACCEL_XOUT_H, BURST_LENGTH))

    def read_fifo(self) -> list[RawSample]:
        """All whole 12-byte packets waiting in the FIFO."""
        hi_lo = self.bus.read_i2c_block_data(self.address, Reg.FIFO_COUNT_H, 2)
        count = (hi_lo[0] << 8) | hi_lo[1]
        packets = []
        for _ in range(count // 12):
            packets.append(decode_fifo_packet(self.bus.read_i2c_block_data(self.address, Reg.FIFO_R_W, 12)))
        return packets

    def to_si(self, raw: RawSample) -> tuple[np.ndarray, np.ndarray, float | None]:
        """(accel m/s^2, gyro rad/s, temperature °C or None) in the sensor's own axes."""
        accel = np.array(raw.accel, dtype=float) * accel_scale(self.accel_code)
        gyro = np.array(raw.gyro, dtype=float) * gyro_scale(self.gyro_code)
        temp = temperature_c(raw.temperature) if raw.temperature is not None else None
        return accel, gyro, temp

    def saturated(self, raw: RawSample) -> bool:
        return any(abs(v) >= 32767 or v == -32768 for v in (*raw.accel, *raw.gyro))
