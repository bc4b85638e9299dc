"""The input monitor's figures (ROS-free)."""

from __future__ import annotations

import math

from imu_velocity.input_monitor import InputMonitor


def test_lost_messages_are_counted_from_holes_in_the_stamps():
    monitor = InputMonitor()
    stamps = [i * 0.01 for i in range(100)] + [i * 0.01 for i in range(120, 200)]
    for k, t in enumerate(stamps):
        monitor.add(t, 1000.0 + k * 0.001)
    assert monitor.lost == 20 and monitor.received == 180
    assert float(monitor.values(1000.5)['stamp_rate_hz']) > 0


def test_a_stamp_that_is_not_finite_spoils_no_figure():
    monitor = InputMonitor()
    for k in range(60):
        monitor.add(math.nan if k == 30 else k * 0.01, 1000.0 + k * 0.01)
    values = monitor.values(1000.6)
    assert monitor.received == 60 and monitor.lost == 0
    assert all(math.isfinite(float(values[key])) for key in ('stamp_rate_hz', 'stamp_jitter_ms', 'input_lag_ms'))
