"""Small rotation helpers on 3x3 matrices (no quaternions needed at this size)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ['exp_so3', 'rot_z', 'skew', 'tilt_from_gravity', 'yaw_of']


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``phi`` (Rodrigues)."""
    angle = math.sqrt(float(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]))
    k = skew(phi)
    if angle < 1e-8:
        return np.eye(3) + k + 0.5 * (k @ k)
    return np.eye(3) + (math.sin(angle) / angle) * k + ((1.0 - math.cos(angle)) / (angle * angle)) * (k @ k)


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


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
