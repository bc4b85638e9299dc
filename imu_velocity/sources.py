"""Where the driver's samples come from, without ROS: the MPU-6050 on I2C, or a replayed series.

The node calls :meth:`I2cSource.poll` / :meth:`ReplaySource.due` from a
timer and publishes what they return.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .calibration import StillCalibration, still_calibration
from .config import I2cConfig
from .errors import DeviceError
from .mpu6050 import Mpu6050, NoiseModel, accel_range, gyro_range
from .types import ImuSample, ImuSeries

__all__ = ['I2cSource', 'ReplaySource']


class ReplaySource:
    """Plays a recorded series back in time: at recorded speed × ``rate`` (0 = all at once), optionally looping.

    ``restamp`` stamps each sample with the time it is due at (the replay's start on the caller's
    clock plus its recorded offset / ``rate``: the recorded spacing, on today's clock) instead of its
    recorded stamp. ``rate``, ``loop`` and ``restamp`` may change while it plays (:meth:`set_rate`).
    """

    def __init__(self, series: ImuSeries, rate: float = 1.0, loop: bool = False, restamp: bool = False,
                 batch: int = 200) -> None:
        if len(series) == 0:
            raise DeviceError(f'{series.source}: nothing to replay')
        self.series = series
        self.rate = rate
        self.loop = loop
        self.restamp = restamp
        self.batch = batch
        self.index = 0
        self.laps = 0
        self.start: float | None = None
        self.finished = False
        self._paused_at: float | None = None

    def set_rate(self, rate: float, now: float) -> None:
        """Play on at ``rate`` from the sample due next, without a jump in its schedule."""
        if self.start is not None and rate > 0 and self.index < len(self.series):
            offset = float(self.series.t[self.index] - self.series.t[0])
            # as fast as possible (rate 0) had no schedule: the next sample is due now
            due_at = self.start + offset / self.rate if self.rate > 0 else now
            self.start = due_at - offset / rate
        self.rate = rate

    def pause(self, now: float) -> None:
        self._paused_at = now

    def resume(self, now: float) -> None:
        """Go on from the sample due next, as if the time paused had not passed."""
        paused_at = self._paused_at
        if paused_at is not None and self.start is not None:
            self.start += now - paused_at
        self._paused_at = None

    def due(self, now: float) -> list[ImuSample]:
        """Samples whose replay time has come; each at most once per lap."""
        if self.finished:
            return []
        if self.start is None:
            self.start = now
        s = self.series
        out: list[ImuSample] = []
        rel = s.t - s.t[0]
        while True:
            if self.index >= len(s):
                if not self.loop:
                    self.finished = True
                    break
                self.index = 0
                self.laps += 1
                self.start = now
            if self.rate > 0:
                if rel[self.index] / self.rate > now - self.start:
                    break
            elif len(out) >= self.batch:
                break
            i = self.index
            if self.restamp:
                out.append(ImuSample(self.start + rel[i] / (self.rate if self.rate > 0 else 1.0), s.accel[i],
                                     s.gyro[i]))
            else:
                out.append(ImuSample(float(s.t[i]), s.accel[i], s.gyro[i],
                                     stamp_ns=None if s.stamp_ns is None else int(s.stamp_ns[i])))
            self.index += 1
        return out


@dataclass
class I2cStatus:
    errors: int = 0
    consecutive_errors: int = 0
    reconfigurations: int = 0
    saturated: int = 0
    last_error: str = ''
    temperature_c: float | None = None
    calibration: StillCalibration | None = None


class I2cSource:
    """The MPU-6050 read through a bus, surviving bus errors with exponential back-off.

    Every I2C call may raise OSError (EIO, NACK, device gone); ``poll``
    catches it, counts it, waits ``retry_initial_s`` doubling to
    ``retry_max_s``, and re-configures the device before the next read (a
    device that lost power wakes up asleep).
    """

    def __init__(self, bus_factory: Callable[[], object], config: I2cConfig,
                 noise: NoiseModel | None = None) -> None:
        self.bus_factory = bus_factory
        self.config = config
        self.noise = noise or NoiseModel()
        self.status = I2cStatus()
        self.device: Mpu6050 | None = None
        self.configured = False
        self.rate_hz = config.sample_rate_hz
        self.retry_at = -math.inf
        self.backoff = config.retry_initial_s

    # -- set-up
    def _configure(self) -> None:
        if self.device is None:
            self.device = Mpu6050(self.bus_factory(), self.config.address)
        c = self.config
        self.rate_hz = self.device.configure(c.gyro_range_code, c.accel_range_code, c.dlpf_cfg,
                                             c.sample_rate_hz, c.use_fifo)
        self.configured = True
        self.status.reconfigurations += 1

    @property
    def accel_variance(self) -> float:
        dev = self.device
        bw = dev.bandwidth_hz if dev else 44.0
        return self.noise.accel_variance(bw, self.config.accel_range_code)

    @property
    def gyro_variance(self) -> float:
        dev = self.device
        bw = dev.bandwidth_hz if dev else 42.0
        return self.noise.gyro_variance(bw, self.config.gyro_range_code)

    @property
    def accel_range(self) -> float:
        return accel_range(self.config.accel_range_code)

    @property
    def gyro_range(self) -> float:
        return gyro_range(self.config.gyro_range_code)

    def use_calibration(self, calibration: StillCalibration | None) -> None:
        self.status.calibration = calibration

    # -- reading
    def poll(self, now: float) -> list[ImuSample]:
        """Samples read now (one burst, or the FIFO's content); [] while backing off or on error."""
        if now < self.retry_at:
            return []
        try:
            if not self.configured:
                self._configure()
            dev = self.device
            raws = dev.read_fifo() if self.config.use_fifo else [dev.read_raw()]
        except (OSError, DeviceError) as exc:
            self._failed(now, exc)
            return []
        self.status.consecutive_errors = 0
        self.backoff = self.config.retry_initial_s
        out = []
        period = 1.0 / self.rate_hz
        for k, raw in enumerate(raws):
            if dev.saturated(raw):
                self.status.saturated += 1
            accel, gyro, temp = dev.to_si(raw)
            if temp is not None:
                self.status.temperature_c = temp
            if self.status.calibration is not None:
                accel, gyro = self.status.calibration.apply(accel, gyro)
            out.append(ImuSample(now - (len(raws) - 1 - k) * period, accel, gyro, temp))
        return out

    def _failed(self, now: float, exc: Exception) -> None:
        s = self.status
        s.errors += 1
        s.consecutive_errors += 1
        s.last_error = f'{type(exc).__name__}: {exc}'
        self.configured = False
        self.retry_at = now + self.backoff
        self.backoff = min(self.backoff * 2.0, self.config.retry_max_s)

    def calibrate(self, samples: list[ImuSample]) -> StillCalibration:
        """Still-start calibration from raw samples (gravity kept on the vertical axis)."""
        accel = np.array([s.accel for s in samples])
        gyro = np.array([s.gyro for s in samples])
        cal = still_calibration(accel, gyro)
        self.status.calibration = cal
        return cal
