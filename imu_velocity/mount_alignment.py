"""The sensor's yaw in the vehicle, found at the first pull-away.

A still start levels the sensor but cannot tell which way the vehicle faces: the filter starts with the
sensor's x axis forward and estimates the mount's yaw from there (a prior of 10°), which holds for a board
turned by tens of degrees but not for one fitted sideways (x pointing left or right), whose forward
acceleration the non-holonomic constraint then takes for sliding. Where the vehicle first drives off after a
still start, the velocity it gains is straight ahead of it: once the filter's speed reaches ``nhc.min_speed``
(before the constraint is ever applied) the direction of that velocity in the vehicle frame is the mount's yaw
error. Turned by more than :data:`ALIGN_MIN_DEG` (beyond anything the prior explains, or a tilt error of a
degree makes of a half-metre-a-second velocity), and by less than 180° minus that (a car reversing out of its
space moves backwards: it is not taken for a sensor fitted backwards), the vehicle frame is turned to it (and,
at the start, the odometry frame with it: :data:`FIRST_METRES`). A drive that starts moving has no pull-away to
weigh until its first standstill re-initialises it. Compiled (numba), over the filter's arrays. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .filter_layout import (C_ALIGN_MOUNT, C_NHC_MIN_SPEED, X_DRIVING_SIGN, X_MOUNT_ALIGNED, X_MOUNT_SLACK_DEG,
                            X_NHC_COUNT, X_STARTED_STILL, X_STILL_UNTIL, X_T, FilterArrays, vehicle_velocity_of)
from .rollback import clear as clear_rollback

__all__ = ['ALIGN_DOUBT_DEG', 'ALIGN_MIN_DEG', 'align_mount', 'turn_vehicle']

ALIGN_MIN_DEG = 45.0
"""the least yaw error of the mount the first pull-away corrects, deg (the prior's 10° four times over)"""
PROMPT_S = 3.0
"""a pull-away's direction is weighed only if the speed reaches ``nhc.min_speed`` within this time of the last
standstill, s: over a creep of tens of seconds at a few tenths of a metre a second the tilt's and the biases' errors
build up a velocity of their own, and turn its direction; a later pull-away, after the next standstill, is weighed
instead"""
STRAIGHT_RATE = 0.1
"""rad/s: a pull-away is weighed only while the vehicle turns slower than this (in a tight turn at a creep the sensor,
ahead of the rear axle, slides sideways at the rate times the lever arm: a parking manoeuvre turns its velocity by
tens of degrees); a later one is weighed instead"""
FIRST_METRES = 5.0
"""within this distance of where its odometry frame began (a still start's first pull-away) the odometry frame turns
with the vehicle's, so that the odometry starts facing along its x axis; further (a re-initialisation mid-drive) only
the vehicle's turns, and the path keeps its shape, m"""
ALIGN_DOUBT_DEG = 20.0
"""how far the mount's yaw may still be off once turned to a pull-away's direction, deg (a creep at a few tenths of
a metre a second turns the velocity by ten degrees as a tilt error of a tenth of a degree builds up): the health
monitor lets the mount turn this much further from where the alignment put it"""


@njit(cache=True, inline='always')
def _turn_rows(m: np.ndarray, first: int, c: float, s: float) -> None:
    """Rows ``first``, ``first`` + 1 of ``m`` turned by the angle of (``c``, ``s``) about z."""
    for j in range(m.shape[1]):
        x, y = m[first, j], m[first + 1, j]
        m[first, j] = c * x - s * y
        m[first + 1, j] = s * x + c * y


@njit(cache=True, inline='always')
def _turn_vector(v: np.ndarray, c: float, s: float) -> None:
    x, y = v[0], v[1]
    v[0] = c * x - s * y
    v[1] = s * x + c * y


@njit(cache=True, inline='always')
def turn_vehicle(a: FilterArrays, angle: float, odometry_too: bool) -> None:
    """The vehicle frame turned by ``angle`` about z (rad): the mount, and its covariance with it; with
    ``odometry_too``, the odometry frame as well (position, velocity and attitude in it, and theirs: the attitude's
    error is the sensor's, the biases the sensor's, they stay), so that the vehicle faces as it did in it."""
    c, s = math.cos(angle), math.sin(angle)
    _turn_rows(a.mount, 0, c, s)
    _turn_rows(a.P, 15, c, s)
    _turn_rows(a.P.T, 15, c, s)
    if odometry_too:
        _turn_vector(a.p, c, s)
        _turn_vector(a.v, c, s)
        _turn_rows(a.R, 0, c, s)
        for first in (0, 3):
            _turn_rows(a.P, first, c, s)
            _turn_rows(a.P.T, first, c, s)
    a.mount_start[:, :] = a.mount
    a.nhc_sum[:] = 0.0
    a.scalars[X_NHC_COUNT] = 0.0
    # the states before belong to the frames before: no rollback may return to them
    clear_rollback(a)


@njit(cache=True, inline='always')
def align_mount(a: FilterArrays, cfg: np.ndarray, gyro: np.ndarray) -> None:
    """Once after a still start, at the first sample the filter's horizontal speed reaches ``nhc.min_speed`` promptly
    after a standstill (:data:`PROMPT_S`) and not turning (:data:`STRAIGHT_RATE`; ``gyro``: the sample's rates):
    turn the vehicle frame to the velocity's direction if the mount's yaw is that far off (module docstring)."""
    s = a.scalars
    if s[X_MOUNT_ALIGNED] or not s[X_STARTED_STILL] or not cfg[C_ALIGN_MOUNT]:
        return
    w = vehicle_velocity_of(a.R, a.v, a.mount)
    forward, left = s[X_DRIVING_SIGN] * w[0], s[X_DRIVING_SIGN] * w[1]
    if forward * forward + left * left < cfg[C_NHC_MIN_SPEED] ** 2 or s[X_T] - s[X_STILL_UNTIL] > PROMPT_S:
        return
    yaw_rate = 0.0
    for i in range(3):
        yaw_rate += a.mount[2, i] * (gyro[i] - a.bg[i])
    if abs(yaw_rate) > STRAIGHT_RATE:
        return
    s[X_MOUNT_ALIGNED] = 1.0
    off = math.atan2(left, forward)
    least = math.radians(ALIGN_MIN_DEG)
    if least < abs(off) < math.pi - least:
        turn_vehicle(a, -off, a.p[0] * a.p[0] + a.p[1] * a.p[1] < FIRST_METRES**2)
        s[X_MOUNT_SLACK_DEG] = ALIGN_DOUBT_DEG
