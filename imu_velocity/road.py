"""The car and the road a simulated drive happens on: what the sensor's mount really goes through.

:class:`CarModel` holds one seeded car: the sensor taped on a few degrees off in roll, pitch and yaw,
a suspension that pitches the body under acceleration and braking and rolls it in curves, an engine
whose firing frequency follows the speed through the gears (idle included: a stop with the engine
running shakes the sensor), and the road: grade that rises and falls along the route, a cross-slope the
car rolls with, roughness that
grows with speed (much more on dirt), body rocking, potholes on dirt and speed bumps on asphalt.
:func:`sensor_motion` turns a route (speed, heading along the distance) into the specific force and
rate the sensor feels, on a fine time grid. Magnitudes are those of the shared real drives (their
still and driving vibration, per axis: README, "The simulator"). ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.signal import butter, sosfilt
from scipy.spatial.transform import Rotation

from .kernels import decaying_sum
from .types import GRAVITY

__all__ = ['CarModel', 'SensorMotion', 'sensor_motion']

PROFILE_SMOOTHING_M = 5.0
"""the road's grade and cross-slope change over at least this distance (vertical curves, the car's wheelbase)"""

GEAR_TOP_SPEED = (4.5, 8.5, 13.0, 18.0, 30.0)
"""m/s at which each gear reaches its shift speed"""
SHIFT_RPM, LAUNCH_RPM = 3000.0, 1200.0


@dataclass(frozen=True)
class CarModel:
    mount_rpy: np.ndarray
    """the sensor's axes turned from the vehicle's (roll, pitch, yaw), rad"""
    grade_std: float
    """spread of the road grade along the route, rad"""
    grade_length_m: float
    """distance over which the grade changes (its correlation length), m"""
    pitch_per_accel: float
    """body pitch (nose down) per m/s² of braking, rad"""
    roll_per_accel: float
    """body roll (outwards) per m/s² of lateral acceleration, rad"""
    idle_rpm: float
    engine_accel: np.ndarray
    """engine vibration at idle per axis, m/s² RMS"""
    engine_gyro: np.ndarray
    """engine vibration at idle per axis, rad/s RMS"""
    road_accel: np.ndarray
    """road vibration per axis at 10 m/s on asphalt, m/s² RMS"""
    road_gyro: np.ndarray
    """road vibration per axis at 10 m/s on asphalt, rad/s RMS"""
    rocking: np.ndarray
    """body rocking (roll, pitch, yaw) at 10 m/s on asphalt, rad RMS"""
    cross_slope_std: float = 0.0
    """spread of the road's cross-slope (camber, banking) along the route, rad: the car rolls with it"""
    cross_slope_length_m: float = 100.0
    """distance over which the cross-slope changes, m"""

    @classmethod
    def draw(cls, rng: np.random.Generator) -> CarModel:
        return cls(
            mount_rpy=np.radians(np.clip(rng.normal(0.0, 1.5, 3), -4.0, 4.0)),
            grade_std=math.atan(rng.uniform(0.01, 0.03)),
            grade_length_m=float(rng.uniform(100.0, 300.0)),
            pitch_per_accel=math.radians(rng.uniform(0.3, 0.6)),
            roll_per_accel=math.radians(rng.uniform(0.3, 0.7)),
            idle_rpm=float(rng.uniform(750.0, 900.0)),
            engine_accel=rng.uniform(0.05, 0.3, 3),
            engine_gyro=np.radians(rng.uniform(0.2, 0.6, 3)),
            road_accel=rng.uniform(0.25, 0.45, 3) * np.array([1.0, 1.0, 1.4]),
            road_gyro=np.radians(rng.uniform(0.6, 1.4, 3)),
            rocking=np.radians(rng.uniform(0.1, 0.25, 3)) * np.array([1.0, 1.0, 0.3]),
        )

    def rpm(self, v: np.ndarray) -> np.ndarray:
        """Engine speed through the gears (first gear from a standstill, idle below walking pace)."""
        tops = np.array(GEAR_TOP_SPEED)
        gear = np.minimum(np.searchsorted(tops, v), tops.size - 1)
        low = np.where(gear > 0, tops[np.maximum(gear - 1, 0)], 0.0)
        frac = np.clip((v - low) / (tops[gear] - low), 0.0, 1.0)
        driving = LAUNCH_RPM + (SHIFT_RPM - LAUNCH_RPM) * frac
        return np.where(v < 0.5, self.idle_rpm, np.maximum(driving, self.idle_rpm))

    def with_cross_slope(self, rng: np.random.Generator) -> CarModel:
        """This car on roads with a cross-slope that spreads 0.5–2 % (camber, banking; the real drives' later
        stops stand 0.8–1.7° of roll from their start), changing over 50–200 m."""
        return replace(self, cross_slope_std=math.atan(rng.uniform(0.005, 0.02)),
                       cross_slope_length_m=float(rng.uniform(50.0, 200.0)))

    def grade(self, s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Road grade along the distance ``s`` (rad): a random hill profile (a process that forgets its
        grade over ``grade_length_m``), so the road on which the car set off is seldom the road it drives
        on, and a standing car keeps its grade. Vertical curves smooth it over a few metres."""
        return _road_profile(s, self.grade_std, self.grade_length_m, rng)

    def cross_slope(self, s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The road's cross-slope along the distance ``s`` (rad, positive: the car rolls right side down),
        the same kind of profile as :meth:`grade`."""
        return _road_profile(s, self.cross_slope_std, self.cross_slope_length_m, rng)


def _road_profile(s: np.ndarray, std: float, length_m: float, rng: np.random.Generator) -> np.ndarray:
    """A random profile along the distance ``s``: a process of spread ``std`` that forgets its value over
    ``length_m``, smoothed over a few metres."""
    ds = np.diff(s, prepend=s[0])
    decay = np.exp(-ds / length_m)
    kicks = rng.standard_normal(s.size) * std * np.sqrt(1.0 - decay**2)
    profile = decaying_sum(decay, kicks, rng.normal(0.0, std))
    return _distance_average(s, profile, PROFILE_SMOOTHING_M)


def _distance_average(s: np.ndarray, x: np.ndarray, span_m: float) -> np.ndarray:
    """``x`` averaged over ``span_m`` of distance around each point (less at the ends of the route): where the
    car stands, ``s`` stands, and so does the average."""
    area = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(s))])
    lo = np.maximum(s - 0.5 * span_m, s[0])
    hi = np.minimum(s + 0.5 * span_m, s[-1])
    width = hi - lo
    wide = width > 1e-9
    out = x.copy()
    out[wide] = (np.interp(hi[wide], s, area) - np.interp(lo[wide], s, area)) / width[wide]
    return out


@dataclass(frozen=True)
class SensorMotion:
    """Fine-grid truth of one drive: what the sensor feels (its own axes) and where the car is."""

    t: np.ndarray
    specific_force: np.ndarray
    rate: np.ndarray
    horizontal_speed: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray


def _band(rng: np.random.Generator, n: int, rate: float, low: float, high: float, order: int = 2) -> np.ndarray:
    sos = butter(order, [low, min(high, 0.45 * rate)], btype='band', fs=rate, output='sos')
    x = sosfilt(sos, rng.standard_normal((n, 3)), axis=0)
    return x / max(float(np.std(x)), 1e-12)


def _lowpass(x: np.ndarray, rate: float, cutoff: float) -> np.ndarray:
    return sosfilt(butter(2, cutoff, fs=rate, output='sos'), x, axis=0)


def _bumps(rng: np.random.Generator, t: np.ndarray, s: np.ndarray, route_m: float,
           dirt: bool) -> tuple[np.ndarray, np.ndarray]:
    """Potholes every 30–90 m on dirt, two or three speed bumps on asphalt (the thesis's spikes): the
    body pitches over each and comes back (an angle, so the gyro and the gravity the accelerometer sees
    agree), and the wheels kick the mount, mostly vertically, with no net change of speed.
    Returns (pitch angle, specific-force kicks) on the grid ``t``."""
    fs = 1.0 / float(t[1] - t[0])
    pitch = np.zeros(t.size)
    kicks = np.zeros((t.size, 3))
    marks = np.cumsum(rng.uniform(30.0, 90.0, 60)) if dirt else np.sort(rng.uniform(80.0, route_m - 80.0, 3))
    width = max(int(0.08 * fs), 3)
    for mark in marks[marks < route_m - 20.0]:
        k = int(np.searchsorted(s, mark))
        if k + 2 * width >= t.size:
            break
        phase = np.linspace(0.0, 2.0 * math.pi, 2 * width)
        amp = rng.uniform(1.0, 2.5) * GRAVITY if dirt else rng.uniform(0.4, 1.0) * GRAVITY
        kicks[k:k + 2 * width, 2] += amp * np.sin(phase)
        kicks[k:k + 2 * width, 0] += 0.3 * amp * np.sin(phase)
        pitch[k:k + 2 * width] += math.radians(rng.uniform(0.5, 1.5)) * 0.5 * (1.0 - np.cos(phase))
    return pitch, kicks


def sensor_motion(car: CarModel, t: np.ndarray, v: np.ndarray, heading_rate: np.ndarray, route_m: float,
                  dirt: bool, rng: np.random.Generator, road_rng: np.random.Generator,
                  ideal: bool = False) -> SensorMotion:
    """The specific force and rate the sensor feels on a fine grid ``t`` (uniform), for a car driving
    at speed ``v`` along the road with heading rate ``heading_rate``. ``ideal``: a level sensor on a flat,
    smooth road in a car without suspension or engine — the exact planar kinematics. ``road_rng`` draws the
    cross-slope profile (its own stream: the rest of the drive does not depend on it)."""
    fs = 1.0 / float(t[1] - t[0])
    n = t.size
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    heading = np.concatenate([[0.0], np.cumsum(0.5 * (heading_rate[1:] + heading_rate[:-1]) * np.diff(t))])
    a_long = np.gradient(v, t)
    a_lat = v * heading_rate
    moving = np.clip(v / 2.0, 0.0, 1.0)
    roughness = moving * np.sqrt(np.clip(v / 10.0, 0.0, 2.0)) * (2.5 if dirt else 1.0)
    if ideal:
        grade = np.zeros(n)
        pitch = np.zeros(n)
        roll = np.zeros(n)
        yaw = heading
    else:
        grade = car.grade(s, rng)
        rocking = _band(rng, n, fs, 0.5, 3.0, order=4) * car.rocking * roughness[:, None]
        bump_pitch, kicks = _bumps(rng, t, s, route_m, dirt)
        # nose down (positive about y, left) when braking and climbing down; outwards roll in a curve
        pitch = -grade - car.pitch_per_accel * _lowpass(a_long, fs, 1.5) + rocking[:, 1] + bump_pitch
        cross_slope = car.cross_slope(s, road_rng)
        roll = car.roll_per_accel * _lowpass(a_lat, fs, 1.5) + rocking[:, 0] + cross_slope
        yaw = heading + rocking[:, 2]
    body = Rotation.from_euler('ZYX', np.stack([yaw, pitch, roll], axis=1))
    horizontal = v * np.cos(grade)
    velocity = np.stack([horizontal * np.cos(heading), horizontal * np.sin(heading), v * np.sin(grade)], axis=1)
    force_world = np.gradient(velocity, t, axis=0) + np.array([0.0, 0.0, GRAVITY])
    force = body.inv().apply(force_world)
    step = (body[:-1].inv() * body[1:]).as_rotvec() * fs
    rate = np.vstack([step[:1], 0.5 * (step[1:] + step[:-1]), step[-1:]])
    if not ideal:
        phase = 2.0 * math.pi * np.cumsum(car.rpm(v) / 60.0 * 2.0) / fs  # four cylinders: two firings a turn
        firing = np.stack([np.sin(phase), np.sin(phase + 2.1), np.sin(phase + 4.2)], axis=1) * math.sqrt(2.0)
        load = 1.0 + 0.5 * moving[:, None]
        force += firing * car.engine_accel * load
        rate += firing[:, ::-1] * car.engine_gyro * load
        force += _band(rng, n, fs, 2.0, 30.0) * car.road_accel * roughness[:, None]
        rate += _band(rng, n, fs, 2.0, 20.0) * car.road_gyro * roughness[:, None]
        force += kicks
        mount = Rotation.from_euler('XYZ', car.mount_rpy).inv()
        force, rate = mount.apply(force), mount.apply(rate)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (velocity[1:, 0] + velocity[:-1, 0]) * np.diff(t))])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (velocity[1:, 1] + velocity[:-1, 1]) * np.diff(t))])
    return SensorMotion(t, force, rate, horizontal, x, y, heading)
