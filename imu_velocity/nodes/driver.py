"""``imu_driver``: publishes sensor_msgs/Imu from an MPU-6050 on I2C, a recording, or a simulated case."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from sensor_msgs.msg import Imu

from ..calibration import StillCalibration
from ..config import DriverConfig
from ..conversions import imu_to_msg
from ..errors import ConfigError, ImuVelocityError
from ..mpu6050 import NoiseModel
from ..input_monitor import InputMonitor
from ..sources import I2cSource, ReplaySource
from ..types import ImuSample
from .common import diagnostic_array, imu_qos, spin_nodes
from .params import ConfigParameters

__all__ = ['ImuDriverNode', 'LifecycleImuDriverNode', 'lifecycle_main', 'main']

REPLAY_TICK_S = 0.005


def smbus_factory(bus: int) -> Callable[[], object]:
    def open_bus():
        from smbus2 import SMBus

        return SMBus(bus)

    return open_bus


class _Driver:
    """What both driver nodes do: one source, one Imu publisher, diagnostics at 1 Hz. The plain node
    does it all when built; the lifecycle node step by step (configure: the source and publisher;
    activate: the timers)."""

    def _declare(self, bus_factory: Callable[[], object] | None) -> None:
        self.config = DriverConfig()
        self.params = ConfigParameters(self, self.config, on_change=self._on_config_change)
        self._bus_factory = bus_factory
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.stats = InputMonitor()
        """what was published: at what wall-clock rate, with what stamps"""
        self.published = 0
        self.saturated = 0
        self.noise = NoiseModel()
        self.i2c: I2cSource | None = None
        self.replay: ReplaySource | None = None
        self._calibration_samples: list[ImuSample] = []
        self._timers: list = []

    def _open_source(self) -> None:
        c = self.config
        if c.source == 'i2c':
            self.i2c = I2cSource(self._bus_factory or smbus_factory(c.i2c.bus), c.i2c, self.noise)
            self._load_calibration()
            self.accel_var, self.gyro_var = self.i2c.accel_variance, self.i2c.gyro_variance
        else:
            self.replay = ReplaySource(self._load_series(), c.bag.rate, c.bag.loop, c.bag.restamp)
            self.accel_var = self.noise.accel_variance(44.0)
            self.gyro_var = self.noise.gyro_variance(42.0)

    def _close_source(self) -> None:
        self.i2c = self.replay = None

    def _start_timers(self) -> None:
        c = self.config
        if self.i2c is not None:
            self._timers.append(self.create_timer(1.0 / c.i2c.sample_rate_hz, self._tick_i2c))
        else:
            self._timers.append(self.create_timer(REPLAY_TICK_S, self._tick_replay))
        self._timers.append(self.create_timer(1.0, self._publish_diagnostics))
        self.get_logger().info(f'source {c.source}, publishing {c.topic} in frame {c.frame_id}')

    def _stop_timers(self) -> None:
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers = []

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
            self.publisher.publish(imu_to_msg(s.t, s.accel, s.gyro, c.frame_id, self.accel_var, self.gyro_var,
                                              s.stamp_ns))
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


class ImuDriverNode(_Driver, Node):
    """The driver, publishing from the moment it is built. ``bus_factory`` replaces smbus2 in tests."""

    def __init__(self, bus_factory: Callable[[], object] | None = None, **kwargs) -> None:
        Node.__init__(self, 'imu_driver', **kwargs)
        self._declare(bus_factory)
        c = self.config
        self.publisher = self.create_publisher(Imu, c.topic, imu_qos(c.reliable, c.queue_depth))
        self._open_source()
        self._start_timers()


class LifecycleImuDriverNode(_Driver, LifecycleNode):
    """The driver as a managed node: configure opens the source (the I2C device, the recording) and
    makes the publisher, activate starts publishing, deactivate pauses (a replay goes on from where it
    was), cleanup lets the source go. A source that cannot be opened fails the configure transition
    with the reason in the log, and the node stays unconfigured."""

    def __init__(self, bus_factory: Callable[[], object] | None = None, **kwargs) -> None:
        LifecycleNode.__init__(self, 'imu_driver', **kwargs)
        self._declare(bus_factory)
        self.publisher = None

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        c = self.config
        try:
            self._open_source()
        except ImuVelocityError as exc:
            self.get_logger().error(f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        self.publisher = self.create_lifecycle_publisher(Imu, c.topic, imu_qos(c.reliable, c.queue_depth))
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_activate(state)
        if self.replay is not None and self.replay.start is not None:
            self.replay.resume(self._now())
        self._start_timers()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_timers()
        if self.replay is not None:
            self.replay.pause(self._now())
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_timers()
        if self.publisher is not None:
            self.destroy_lifecycle_publisher(self.publisher)
            self.publisher = None
        self._close_source()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_timers()
        self._close_source()
        return TransitionCallbackReturn.SUCCESS


def main(args=None) -> int:
    """Spin the driver; a replay that is not looping ends the process a second after its last sample
    (as ``ros2 bag play`` does), with the 'replay finished' diagnostics sent."""
    return spin_nodes([ImuDriverNode], args if args is not None else sys.argv,
                      stop_when=lambda nodes: nodes[0].finished, linger_s=1.5)


def lifecycle_main(args=None) -> int:
    """The managed driver: it waits, unconfigured, for its lifecycle transitions."""
    return spin_nodes([LifecycleImuDriverNode], args if args is not None else sys.argv)


if __name__ == '__main__':
    sys.exit(main())
