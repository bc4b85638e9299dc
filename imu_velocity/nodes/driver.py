"""``imu_driver``: publishes sensor_msgs/Imu from an MPU-6050 on I2C, a recording, or a simulated case."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import Imu

from ..calibration import StillCalibration
from ..config import DriverConfig
from ..conversions import imu_to_msg
from ..errors import ConfigError
from ..mpu6050 import NoiseModel
from ..input_monitor import InputMonitor
from ..sources import I2cSource, ReplaySource
from ..types import ImuSample
from .common import diagnostic_array, imu_qos, spin_nodes
from .params import ConfigParameters

__all__ = ['ImuDriverNode', 'main']

REPLAY_TICK_S = 0.005


def smbus_factory(bus: int) -> Callable[[], object]:
    def open_bus():
        from smbus2 import SMBus

        return SMBus(bus)

    return open_bus


class ImuDriverNode(Node):
    """One source, one Imu publisher, diagnostics at 1 Hz. ``bus_factory`` replaces smbus2 in tests."""

    def __init__(self, bus_factory: Callable[[], object] | None = None, **kwargs) -> None:
        super().__init__('imu_driver', **kwargs)
        self.config = DriverConfig()
        self.params = ConfigParameters(self, self.config, on_change=self._on_config_change)
        c = self.config
        self.publisher = self.create_publisher(Imu, c.topic, imu_qos(c.reliable, c.queue_depth))
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.stats = InputMonitor()
        """what was published: at what wall-clock rate, with what stamps"""
        self.published = 0
        self.saturated = 0
        self.noise = NoiseModel()
        self.i2c: I2cSource | None = None
        self.replay: ReplaySource | None = None
        self._calibration_samples: list[ImuSample] = []
        if c.source == 'i2c':
            self.i2c = I2cSource(bus_factory or smbus_factory(c.i2c.bus), c.i2c, self.noise)
            self._load_calibration()
            period = 1.0 / c.i2c.sample_rate_hz
            self.accel_var, self.gyro_var = self.i2c.accel_variance, self.i2c.gyro_variance
            self.timer = self.create_timer(period, self._tick_i2c)
        else:
            series = self._load_series()
            self.replay = ReplaySource(series, c.bag.rate, c.bag.loop, c.bag.restamp)
            self.accel_var = self.noise.accel_variance(44.0)
            self.gyro_var = self.noise.gyro_variance(42.0)
            self.timer = self.create_timer(REPLAY_TICK_S, self._tick_replay)
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(f'source {c.source}, publishing {c.topic} in frame {c.frame_id}')

    # -- sources
    def _load_series(self):
        c = self.config
        if c.source == 'bag':
            from ..bagio import read_recording_imu

            if not c.bag.path:
                raise ConfigError('imu_driver: bag.path is required when source is bag')
            return read_recording_imu(Path(c.bag.path), c.bag.topic or None)
        from ..simulator import simulate

        imu, _ = simulate(c.sim.case, c.sim.rate_hz, c.sim.seed)
        return imu

    def _on_config_change(self, _names: list[str]) -> None:
        """A replay takes its speed, looping and stamping from the parameters as they are set."""
        if self.replay is not None:
            c = self.config.bag
            self.replay.loop, self.replay.restamp = c.loop, c.restamp
            self.replay.set_rate(c.rate, self._now())

    def _load_calibration(self) -> None:
        c = self.config.i2c
        if c.calibration_file and Path(c.calibration_file).exists() and not c.calibrate_on_start:
            self.i2c.use_calibration(StillCalibration.load(c.calibration_file))
            self.get_logger().info(f'calibration loaded from {c.calibration_file}')

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _tick_i2c(self) -> None:
        samples = self.i2c.poll(self._now())
        if not samples and self.i2c.status.consecutive_errors:
            s = self.i2c.status
            self.get_logger().warning(f'I2C error ({s.errors} so far): {s.last_error}; retrying',
                                      throttle_duration_sec=2.0)
        c = self.config.i2c
        if c.calibrate_on_start and self.i2c.status.calibration is None:
            self._calibration_samples += samples
            if len(self._calibration_samples) >= c.calibration_seconds * self.i2c.rate_hz:
                cal = self.i2c.calibrate(self._calibration_samples)
                if c.calibration_file:
                    cal.save(c.calibration_file)
                self.get_logger().info(f'still-start calibration: gyro bias {cal.gyro_bias}, '
                                       f'accel offset {cal.accel_offset}')
            return
        self._publish(samples)

    def _tick_replay(self) -> None:
        waiting = self.config.bag.wait_for_subscribers
        if self.replay.start is None and self.publisher.get_subscription_count() < waiting:
            return
        self._publish(self.replay.due(self._now()))

    def _publish(self, samples: list[ImuSample]) -> None:
        c = self.config
        limit = self.replay.series.accel_range if self.replay is not None else None
        for s in samples:
            if limit and max(abs(v) for v in s.accel) >= 0.999 * limit:
                self.saturated += 1
            self.publisher.publish(imu_to_msg(s.t, s.accel, s.gyro, c.frame_id, self.accel_var, self.gyro_var))
            self.stats.add(s.t, time.time())
            self.published += 1

    @property
    def finished(self) -> bool:
        return self.replay is not None and self.replay.finished

    def _publish_diagnostics(self) -> None:
        values: dict[str, object] = {'source': self.config.source, 'published': self.published,
                                     **self.stats.values(time.time(), 'publish')}
        level, message = DiagnosticStatus.OK, 'ok'
        if self.i2c is not None:
            s = self.i2c.status
            values.update({'i2c_errors': s.errors, 'saturated_samples': s.saturated,
                           'temperature_c': '' if s.temperature_c is None else f'{s.temperature_c:.2f}',
                           'last_error': s.last_error})
            if s.consecutive_errors:
                level, message = DiagnosticStatus.ERROR, f'I2C failing: {s.last_error}'
        else:
            values['saturated_samples'] = self.saturated
            if self.finished:
                message = 'replay finished'
        self.diagnostics.publish(diagnostic_array(self, 'imu_velocity: imu_driver', level, message, values))


def main(args=None) -> int:
    """Spin the driver; a replay that is not looping ends the process a second after its last sample
    (as ``ros2 bag play`` does), with the 'replay finished' diagnostics sent."""
    return spin_nodes([ImuDriverNode], args if args is not None else sys.argv,
                      stop_when=lambda nodes: nodes[0].finished, linger_s=1.5)


if __name__ == '__main__':
    sys.exit(main())
