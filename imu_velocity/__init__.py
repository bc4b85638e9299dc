"""imu_velocity: velocity and odometry from a low-cost MEMS IMU (MPU-6050).

The package is split into ROS-free modules (``types``, ``integration``,
``kalman``, ``strapdown``, ``deadreckoning``, ``calibration``, ``mpu6050``,
``simulator``, ``importers``, ``analysis``, ``config``) and the ROS-facing
ones (``conversions`` for messages, ``bagio`` and ``bagwriter`` for rosbags, ``nodes`` for rclpy).
"""

from __future__ import annotations

__version__ = '0.1.0'
__all__ = ['__version__']
