from __future__ import annotations

import errno
import math

import numpy as np
import pytest

from imu_velocity.config import I2cConfig
from imu_velocity.emulator import EmulatedMpu6050
from imu_velocity.errors import DeviceError
from imu_velocity.mpu6050 import Mpu6050, Reg, decode_burst
from imu_velocity.sources import I2cSource
from imu_velocity.types import GRAVITY

ACCEL = np.array([0.9, -1.7, GRAVITY + 0.4])
GYRO = np.radians([12.0, -30.0, 100.0])


def signal(_t):
    return ACCEL, GYRO, 31.0


@pytest.mark.parametrize('code', [0, 1, 2, 3])
def test_all_four_accel_ranges_decode_to_si(code):
    emu = EmulatedMpu6050(signal)
    dev = Mpu6050(emu)
    dev.configure(gyro_code=3, accel_code=code, dlpf_cfg=3, sample_rate_hz=100)
    accel, _, temp = dev.to_si(dev.read_raw())
    lsb = [16384, 8192, 4096, 2048][code]
    np.testing.assert_allclose(accel, ACCEL, atol=GRAVITY / lsb)
    assert emu.regs[Reg.ACCEL_CONFIG] == code << 3
    assert temp == pytest.approx(31.0, abs=0.01)


@pytest.mark.parametrize('code', [0, 1, 2, 3])
def test_all_four_gyro_ranges_decode_to_si(code):
    emu = EmulatedMpu6050(signal)
    dev = Mpu6050(emu)
    dev.configure(gyro_code=code, accel_code=3, dlpf_cfg=3, sample_rate_hz=100)
    _, gyro, _ = dev.to_si(dev.read_raw())
    lsb = [131, 65.5, 32.8, 16.4][code]
    expected = np.clip(GYRO, -math.radians(32767 / lsb), math.radians(32767 / lsb))
    np.testing.assert_allclose(gyro, expected, atol=math.radians(1 / lsb))


def test_range_change_changes_scaling_and_saturation():
    emu = EmulatedMpu6050(lambda t: (np.array([0.0, 0.0, 3.0 * GRAVITY]), np.zeros(3), 25.0))
    dev = Mpu6050(emu)
    dev.configure(0, 0, 3, 100)  # ±2 g: 3 g saturates
    raw = dev.read_raw()
    assert raw.accel[2] == 32767 and dev.saturated(raw)
    dev.configure(0, 1, 3, 100)  # ±4 g
    raw = dev.read_raw()
    assert not dev.saturated(raw)
    assert dev.to_si(raw)[0][2] == pytest.approx(3.0 * GRAVITY, rel=1e-3)


def test_sleeping_device_reads_zero_until_woken():
    emu = EmulatedMpu6050(signal)
    assert emu.asleep
    assert decode_burst(emu.read_i2c_block_data(0x68, Reg.ACCEL_XOUT_H, 14)).accel == (0, 0, 0)
    Mpu6050(emu).configure(0, 0, 3, 100)
    assert not emu.asleep


def test_who_am_i_and_address_checks():
    with pytest.raises(DeviceError, match='0x68 or 0x69'):
        Mpu6050(EmulatedMpu6050(), 0x70)
    emu = EmulatedMpu6050()
    emu.regs[Reg.WHO_AM_I] = 0x12
    with pytest.raises(DeviceError, match='WHO_AM_I=0x12'):
        Mpu6050(emu).check_identity()
    with pytest.raises(OSError):
        Mpu6050(EmulatedMpu6050(address=0x69), 0x68).check_identity()


def test_sample_rate_divider():
    emu = EmulatedMpu6050()
    assert Mpu6050(emu).configure(0, 0, 3, 200.0) == pytest.approx(200.0)
    assert emu.regs[Reg.SMPLRT_DIV] == 4
    assert emu.regs[Reg.CONFIG] == 3


def test_fifo_packets():
    emu = EmulatedMpu6050(signal)
    dev = Mpu6050(emu)
    dev.configure(0, 2, 3, 100, use_fifo=True)
    emu.produce_fifo_samples(5)
    packets = dev.read_fifo()
    assert len(packets) == 5
    np.testing.assert_allclose(dev.to_si(packets[0])[0], ACCEL, atol=GRAVITY / 4096)


def test_i2c_source_survives_faults_with_backoff():
    emu = EmulatedMpu6050(signal)
    source = I2cSource(lambda: emu, I2cConfig(retry_initial_s=0.1, retry_max_s=0.4))
    assert len(source.poll(0.0)) == 1
    emu.fail_next(1, errno.EIO)
    assert source.poll(0.01) == []
    assert source.status.errors == 1 and 'EIO' in source.status.last_error
    assert source.poll(0.05) == []  # backing off: the bus is not touched
    assert source.status.errors == 1
    assert len(source.poll(0.2)) == 1  # retried, reconfigured, reading again
    emu.unplug()
    t = 1.0
    for _ in range(4):
        source.poll(t)
        t += 1.0
    assert source.status.errors == 5 and source.backoff == pytest.approx(0.4)
    emu.plug()  # comes back asleep: the source must wake it again
    samples = source.poll(t)
    assert len(samples) == 1 and not emu.asleep
    np.testing.assert_allclose(samples[0].accel, ACCEL, atol=0.01)
    assert source.status.reconfigurations == 3
