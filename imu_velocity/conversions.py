"""Conversions between rclpy messages and the package's plain types (the only module that does this)."""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TransformStamped, TwistWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import Imu

from .rotation import yaw_from_quaternion
from .strapdown import Estimate
from .types import split_stamp

__all__ = [
    'mount_transform',
    'odometry_transform',
    'estimate_to_odometry',
    'estimate_to_twist',
    'imu_from_msg',
    'imu_to_msg',
    'path_from_msg',
    'planar_odometry',
    'planar_poses',
    'stamp_to_seconds',
    'seconds_to_stamp',
]


def seconds_to_stamp(t: float) -> Time:
    sec, nsec = split_stamp(t)
    return Time(sec=sec, nanosec=nsec)


def stamp_to_seconds(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def imu_to_msg(t: float, accel, gyro, frame_id: str, accel_var: float, gyro_var: float,
               stamp_ns: int | None = None) -> Imu:
    """An Imu message without orientation (orientation_covariance[0] = -1), covariances diagonal;
    stamped ``stamp_ns`` exactly when given, else ``t``."""
    msg = Imu()
    if stamp_ns is not None:
        msg.header.stamp = Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))
    else:
        msg.header.stamp = seconds_to_stamp(t)
    msg.header.frame_id = frame_id
    msg.orientation.w = 1.0
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (float(v) for v in gyro)
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (float(v) for v in accel)
    for i in (0, 4, 8):
        msg.angular_velocity_covariance[i] = gyro_var
        msg.linear_acceleration_covariance[i] = accel_var
    return msg


def imu_from_msg(msg: Imu) -> tuple[float, np.ndarray, np.ndarray]:
    a, g = msg.linear_acceleration, msg.angular_velocity
    return stamp_to_seconds(msg.header.stamp), np.array([a.x, a.y, a.z]), np.array([g.x, g.y, g.z])


def _yaw_quaternion(msg_orientation, yaw: float) -> None:
    msg_orientation.x = 0.0
    msg_orientation.y = 0.0
    msg_orientation.z = math.sin(yaw / 2.0)
    msg_orientation.w = math.cos(yaw / 2.0)


def estimate_to_odometry(e: Estimate, frame_id: str, child_frame_id: str, msg: Odometry | None = None) -> Odometry:
    """REP-105 odometry: pose (x, y, heading) in ``frame_id``, twist in ``child_frame_id``.

    Pass ``msg`` to refill a message the caller keeps (building nested messages is the slow part).
    """
    msg = msg if msg is not None else Odometry()
    msg.header.stamp = seconds_to_stamp(e.t)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(e.position[0]), float(e.position[1])
    _yaw_quaternion(msg.pose.pose.orientation, e.heading)
    pose = np.zeros((6, 6))
    pose[0:2, 0:2] = e.pose_covariance[0:2, 0:2]
    pose[0:2, 5] = pose[5, 0:2] = e.pose_covariance[0:2, 2]
    pose[5, 5] = e.pose_covariance[2, 2]
    pose[2, 2] = pose[3, 3] = pose[4, 4] = 1e6  # z, roll, pitch: not estimated for a planar output
    msg.pose.covariance = pose.ravel()
    _fill_twist(msg.twist, e)
    return msg


def _fill_twist(twist_with_covariance, e: Estimate) -> None:
    v = e.velocity_body
    linear = twist_with_covariance.twist.linear
    linear.x, linear.y, linear.z = float(v[0]), float(v[1]), float(v[2])
    twist_with_covariance.twist.angular.z = float(e.yaw_rate)
    twist = np.zeros((6, 6))
    twist[0:3, 0:3] = e.twist_covariance[0:3, 0:3]
    twist[3, 3] = twist[4, 4] = 1e6
    twist[5, 5] = e.twist_covariance[3, 3]
    twist_with_covariance.covariance = twist.ravel()


def odometry_transform(odom: Odometry, msg: TransformStamped | None = None) -> TransformStamped:
    """The transform an Odometry message states (``header.frame_id`` → ``child_frame_id``), for /tf:
    the same stamp and pose, so a TF lookup and the odometry always agree."""
    msg = msg if msg is not None else TransformStamped()
    msg.header.stamp = odom.header.stamp
    msg.header.frame_id = odom.header.frame_id
    msg.child_frame_id = odom.child_frame_id
    p, t = odom.pose.pose.position, msg.transform.translation
    t.x, t.y, t.z = p.x, p.y, p.z
    msg.transform.rotation = odom.pose.pose.orientation
    return msg


def mount_transform(t: float, parent: str, child: str, rotation: np.ndarray,
                    translation: np.ndarray) -> TransformStamped:
    """Where the sensor (``child``) sits in the vehicle (``parent``): ``rotation`` takes sensor-frame
    vectors into the vehicle frame; ``translation`` is the sensor's position there, m."""
    from scipy.spatial.transform import Rotation

    msg = TransformStamped()
    msg.header.stamp = seconds_to_stamp(t)
    msg.header.frame_id = parent
    msg.child_frame_id = child
    tr = msg.transform.translation
    tr.x, tr.y, tr.z = (float(v) for v in translation)
    q = msg.transform.rotation
    q.x, q.y, q.z, q.w = (float(v) for v in Rotation.from_matrix(rotation).as_quat())
    return msg


def estimate_to_twist(e: Estimate, child_frame_id: str,
                      msg: TwistWithCovarianceStamped | None = None) -> TwistWithCovarianceStamped:
    msg = msg if msg is not None else TwistWithCovarianceStamped()
    msg.header.stamp = seconds_to_stamp(e.t)
    msg.header.frame_id = child_frame_id
    _fill_twist(msg.twist, e)
    return msg


UNKNOWN_VARIANCE = 1e6
"""the variance a baseline's odometry states: double integration has no noise model, so unknown (not 0)"""


def planar_odometry(t: float, xy, heading: float, velocity_xy, frame_id: str, child_frame_id: str,
                    yaw_rate: float = 0.0) -> Odometry:
    """Odometry of a baseline method: pose, body velocity and yaw rate. Its covariances are
    :data:`UNKNOWN_VARIANCE` on the diagonal: a fusion node must not trust it."""
    msg = Odometry()
    msg.header.stamp = seconds_to_stamp(t)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(xy[0]), float(xy[1])
    _yaw_quaternion(msg.pose.pose.orientation, heading)
    c, s = math.cos(heading), math.sin(heading)
    msg.twist.twist.linear.x = float(c * velocity_xy[0] + s * velocity_xy[1])
    msg.twist.twist.linear.y = float(-s * velocity_xy[0] + c * velocity_xy[1])
    msg.twist.twist.angular.z = float(yaw_rate)
    unknown = (np.eye(6) * UNKNOWN_VARIANCE).ravel()
    msg.pose.covariance = unknown
    msg.twist.covariance = unknown
    return msg


def planar_poses(t: np.ndarray, xy: np.ndarray, heading: np.ndarray, frame_id: str) -> list[PoseStamped]:
    """Planar poses (z = 0) for a nav_msgs/Path."""
    poses = []
    for k in range(t.size):
        pose = PoseStamped()
        pose.header.stamp = seconds_to_stamp(float(t[k]))
        pose.header.frame_id = frame_id
        pose.pose.position.x, pose.pose.position.y = float(xy[k, 0]), float(xy[k, 1])
        _yaw_quaternion(pose.pose.orientation, float(heading[k]))
        poses.append(pose)
    return poses


def path_from_msg(msg: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stamps, (x, y) and yaw of a nav_msgs/Path's poses."""
    t = np.array([stamp_to_seconds(p.header.stamp) for p in msg.poses])
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses]).reshape(-1, 2)
    heading = np.array([yaw_from_quaternion(o.x, o.y, o.z, o.w) for o in (p.pose.orientation for p in msg.poses)])
    return t, xy, heading
