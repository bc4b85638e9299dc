"""A register-level MPU-6050 emulator behind the :class:`~imu_velocity.mpu6050.I2cBus` calls.

It honours the configuration registers the driver writes (sleep bit, range
codes, FIFO enable), scales a physical signal into int16 registers with
saturation, and can inject bus faults (EIO, NACK) or vanish from the bus.
"""

from __future__ import annotations

import errno
import math
import struct
from collections import deque
from collections.abc import Callable

import numpy as np

from .mpu6050 import ACCEL_LSB_PER_G, GYRO_LSB_PER_DPS, Reg, WHO_AM_I_VALUE
from .types import GRAVITY

__all__ = ['EmulatedMpu6050', 'Signal']

Signal = Callable[[float], tuple[np.ndarray, np.ndarray, float]]
"""t (s) → (accel m/s², gyro rad/s, temperature °C) in the sensor axes."""


def _still_level(_t: float) -> tuple[np.ndarray, np.ndarray, float]:
    return np.array([0.0, 0.0, GRAVITY]), np.zeros(3), 25.0


def _int16(value: float) -> int:
    return int(max(-32768, min(32767, round(value))))


class EmulatedMpu6050:
    """One emulated device on an emulated bus; ``clock()`` gives the time the signal is sampled at."""

    def __init__(self, signal: Signal = _still_level, address: int = 0x68,
                 clock: Callable[[], float] | None = None) -> None:
        self.signal = signal
        self.address = address
        self.regs = bytearray(128)
        self.regs[Reg.WHO_AM_I] = WHO_AM_I_VALUE
        self.regs[Reg.PWR_MGMT_1] = 0x40  # sleeping after power-on
        self.fifo: deque[int] = deque(maxlen=1024)
        self._time = 0.0
        self.clock = clock or self._tick
        self.pending_faults: deque[int] = deque()
        self.present = True
        self.reads = 0

    def _tick(self) -> float:
        self._time += 0.01
        return self._time

    # -- fault injection
    def fail_next(self, count: int = 1, code: int = errno.EIO) -> None:
        self.pending_faults.extend([code] * count)

    def unplug(self) -> None:
        self.present = False

    def plug(self) -> None:
        self.present = True
        self.regs[Reg.PWR_MGMT_1] = 0x40  # a device that lost power comes back asleep

    def _check(self, addr: int) -> None:
        if not self.present or addr != self.address:
            raise OSError(errno.EREMOTEIO, 'Remote I/O error (no ACK)')
        if self.pending_faults:
            code = self.pending_faults.popleft()
            raise OSError(code, errno.errorcode.get(code, 'I2C error'))

    # -- register model
    @property
    def asleep(self) -> bool:
        return bool(self.regs[Reg.PWR_MGMT_1] & 0x40)

    def _sample_registers(self) -> bytes:
        if self.asleep:
            return bytes(14)
        accel, gyro, temp = self.signal(self.clock())
        a_lsb = ACCEL_LSB_PER_G[(self.regs[Reg.ACCEL_CONFIG] >> 3) & 3] / GRAVITY
        g_lsb = GYRO_LSB_PER_DPS[(self.regs[Reg.GYRO_CONFIG] >> 3) & 3] / math.radians(1.0)
        values = [_int16(v * a_lsb) for v in accel]
        values.append(_int16((temp - 36.53) * 340.0))
        values += [_int16(v * g_lsb) for v in gyro]
        return struct.pack('>7h', *values)

    def produce_fifo_samples(self, count: int = 1) -> None:
        """Let ``count`` sample periods pass: the FIFO fills if enabled."""
        if not (self.regs[Reg.USER_CTRL] & 0x40) or self.regs[Reg.FIFO_EN] & 0x78 != 0x78:
            return
        for _ in range(count):
            data = self._sample_registers()
            self.fifo.extend(data[0:6] + data[8:14])

    def read_byte_data(self, i2c_addr: int, register: int) -> int:
        self._check(i2c_addr)
        return self.read_i2c_block_data(i2c_addr, register, 1)[0]

    def write_byte_data(self, i2c_addr: int, register: int, value: int) -> None:
        self._check(i2c_addr)
        if register == Reg.PWR_MGMT_1 and value & 0x80:
            self.regs[:] = bytearray(128)
            self.regs[Reg.WHO_AM_I] = WHO_AM_I_VALUE
            self.regs[Reg.PWR_MGMT_1] = 0x40
            return
        if register == Reg.USER_CTRL and value & 0x04:
            self.fifo.clear()
            value &= ~0x04
        if register != Reg.WHO_AM_I:
            self.regs[register] = value & 0xFF

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int) -> list[int]:
        self._check(i2c_addr)
        self.reads += 1
        if register == Reg.ACCEL_XOUT_H and length == 14:
            return list(self._sample_registers())
        if register == Reg.FIFO_COUNT_H:
            n = len(self.fifo)
            return [(n >> 8) & 0xFF, n & 0xFF][:length]
        if register == Reg.FIFO_R_W:
            return [self.fifo.popleft() if self.fifo else 0 for _ in range(length)]
        if Reg.ACCEL_XOUT_H <= register < Reg.ACCEL_XOUT_H + 14:
            data = self._sample_registers()
            start = register - Reg.ACCEL_XOUT_H
            return list(data[start:start + length])
        return list(self.regs[register:register + length])
