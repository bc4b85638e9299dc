"""Small rotation helpers on 3x3 matrices (no quaternions needed at this size)."""

from __future__ import annotations

import math

import numpy as np

from .kernels import rodrigues

__all__ = ['exp_so3', 'rot_z', 'rotate_planar', 'skew', 'tilt_from_gravity', 'yaw_from_quaternion', 'yaw_of']


def skew(v: np.ndarray) -> np.ndarray:
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``phi`` (Rodrigues)."""
    out = np.empty((3, 3))
    rodrigues(float(phi[0]), float(phi[1]), float(phi[2]), out)
    return out


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate_planar(angle, xy: np.ndarray) -> np.ndarray:
    """(x, y) vectors, the last axis, turned counter-clockwise by ``angle`` (one, or one per row), rad."""
    c, s = np.cos(angle), np.sin(angle)
    x, y = xy[..., 0], xy[..., 1]
    return np.stack([c * x - s * y, s * x + c * y], axis=-1)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading (rotation about z) of a unit quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_of(rotation: np.ndarray) -> float:
    """Heading of the body x axis in the world x-y plane."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


def tilt_from_gravity(specific_force: np.ndarray) -> np.ndarray:
    """World-from-body rotation with zero yaw whose body frame reads ``specific_force`` when still.

    A still accelerometer reads the reaction to gravity, +g along the world
    z axis expressed in the body frame.
    """
    f = np.asarray(specific_force, dtype=float)
    roll = math.atan2(f[1], f[2])
    pitch = math.atan2(-f[0], math.hypot(f[1], f[2]))
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return ry @ rx
