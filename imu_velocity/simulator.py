"""Seeded simulator of the thesis's 16 test cases (brief: straight/curve × asphalt/dirt × slow/fast ×
range), and a longer urban stop-and-go route (case 17).

Each case is a route driven from standstill to standstill, the engine idling at both ends (and at
the urban route's stops), by a car with a jerk-limited speed profile. The car and road
(:mod:`imu_velocity.road`: mount tilt, grade, suspension pitch and roll, engine and road vibration,
potholes and speed bumps) give the specific force and rate at the sensor on a 1 kHz grid; the
sensor's DLPF filters them there, the sensor samples them on its own clock and the Arduino logger
stamps them in whole milliseconds as it reads the FIFO (:func:`~imu_velocity.sensor_model.logger_times`),
and the
MPU-6050 unit (:class:`~imu_velocity.sensor_model.Mpu6050Unit`: offsets, temperature drift, bias
wander, sensitivity, non-linearity, cross-axis, noise, int16 quantisation and saturation) reports
them. Axes: x forward / y left / z up, gravity included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.signal import butter, sosfilt, sosfilt_zi

from .mpu6050 import accel_range, gyro_range
from .road import CarModel, SensorMotion, sensor_motion
from .sensor_model import Mpu6050Unit, dlpf_for_rate, logger_times, measure
from .types import GroundTruth, ImuSeries

__all__ = ['ALL_CASES', 'CASES', 'DEFAULT_SEED', 'URBAN_CASE', 'Scenario', 'drawn', 'scenario', 'simulate']

_SHAPES = ('straight', 'straight', 'curve', 'curve', 'straight', 'straight', 'curve', 'curve')
_SURFACES = ('asphalt',) * 4 + ('dirt',) * 4
_SPEEDS = ('slow', 'fast') * 4
URBAN_CASE = 17


@dataclass(frozen=True)
class Scenario:
    case: int
    shape: str
    surface: str
    speed: str
    range: str
    route_m: float
    max_speed_mps: float

    @property
    def name(self) -> str:
        return f'case{self.case:02d}_{self.shape}_{self.surface}_{self.speed}_{self.range}'

    @property
    def range_codes(self) -> tuple[int, int]:
        """(gyro FS_SEL, accel AFS_SEL): low = ±250 °/s, ±2 g; high = ±2000 °/s, ±16 g."""
        return (0, 0) if self.range == 'low' else (3, 3)

    @property
    def file_stem(self) -> str:
        """The thesis logger's file name: G{g}A{a}R{route} (routes 0-7 the thesis's, 8 the urban one)."""
        g, a = self.range_codes
        return f'G{g}A{a}R{8 if self.case == URBAN_CASE else (self.case - 1) % 8}'


def scenario(case: int) -> Scenario:
    if not 1 <= case <= URBAN_CASE:
        raise ValueError(f'case must be 1..{URBAN_CASE}, got {case}')
    if case == URBAN_CASE:
        legs = _urban_legs()
        return Scenario(case, 'urban', 'asphalt', 'stopgo', 'low', sum(leg.distance_m for leg in legs),
                        max(leg.max_speed_mps for leg in legs))
    i = (case - 1) % 8
    rng = np.random.default_rng(1000 + i)
    route = 556.0 if i == 1 else float(np.round(rng.uniform(500.0, 800.0)))
    fast = _SPEEDS[i] == 'fast'
    vmax = float(rng.uniform(11.0, 13.5)) if fast else float(rng.uniform(5.0, 6.0))
    return Scenario(case, _SHAPES[i], _SURFACES[i], _SPEEDS[i], 'low' if case <= 8 else 'high', route, vmax)


_FINE_HZ = 1000.0
_STILL_START_S = 6.0
_STILL_END_S = 4.0
_TURN_RADIUS_M, _TURN_RAMP_M = 45.0, 20.0


@dataclass(frozen=True)
class _Leg:
    distance_m: float
    max_speed_mps: float
    stop_after_s: float
    turn: int
    """+1 a 90° left turn in the middle of the leg, -1 right, 0 none"""


def _urban_legs() -> list[_Leg]:
    """The urban route: seven legs between stops at junctions and lights (5–25 s, engine idling)."""
    rng = np.random.default_rng(1000 + URBAN_CASE)
    legs = []
    for _ in range(7):
        turn = int(rng.choice([-1, 0, 1]))
        vmax = float(rng.uniform(7.0, 9.0) if turn else rng.uniform(9.0, 13.0))
        legs.append(_Leg(float(np.round(rng.uniform(200.0, 450.0))), vmax, float(rng.uniform(5.0, 25.0)), turn))
    return legs[:-1] + [replace(legs[-1], stop_after_s=_STILL_END_S)]


def _legs(sc: Scenario) -> list[_Leg]:
    if sc.case == URBAN_CASE:
        return _urban_legs()
    return [_Leg(sc.route_m, sc.max_speed_mps, _STILL_END_S, 1 if sc.shape == 'curve' else 0)]


CASES = tuple(scenario(c) for c in range(1, 17))
"""the thesis's sixteen cases"""
ALL_CASES = CASES + (scenario(URBAN_CASE),)


def _leg_speed(distance_m: float, vmax: float, rng: np.random.Generator) -> np.ndarray:
    """Fine-grid speed of one leg: raised-cosine acceleration, cruise with slow variation, braking;
    scaled so the leg's length is exact."""
    dt = 1.0 / _FINE_HZ
    vmax = min(vmax, math.sqrt(distance_m * 1.2))  # a short leg never reaches a high speed
    accel_peak = 2.4 if vmax < 8 else 3.0
    t_acc = 2.0 * vmax / accel_peak
    t_brake = 2.0 * vmax / 3.2
    brake_dist = vmax * t_brake / 2.0
    phase = rng.uniform(0, 2 * math.pi)
    ta = np.arange(0, t_acc, dt)
    v = list(vmax * (ta / t_acc - np.sin(2 * math.pi * ta / t_acc) / (2 * math.pi)))
    s = float(np.sum(v) * dt)
    k = 0
    while s < distance_m - brake_dist:
        vk = vmax * (1.0 + 0.06 * math.sin(2 * math.pi * k * dt / 17.0 + phase) * min(k * dt / 5.0, 1.0))
        v.append(vk)
        s += vk * dt
        k += 1
    tb = np.arange(0, t_brake, dt)
    v += list(v[-1] * (1 - (tb / t_brake - np.sin(2 * math.pi * tb / t_brake) / (2 * math.pi))))
    leg = np.maximum(np.array(v), 0.0)
    return leg * distance_m / (float(np.sum(0.5 * (leg[1:] + leg[:-1]))) * dt)


def _route(sc: Scenario, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fine-grid (t, speed, heading rate) of the whole route, standstills included."""
    pieces = [np.zeros(int(_STILL_START_S * _FINE_HZ))]
    turns: list[tuple[float, int]] = []
    s0 = 0.0
    for leg in _legs(sc):
        pieces.append(_leg_speed(leg.distance_m, leg.max_speed_mps, rng))
        pieces.append(np.zeros(int(leg.stop_after_s * _FINE_HZ)))
        if leg.turn:
            turns.append((s0 + leg.distance_m / 2.0, leg.turn))
        s0 += leg.distance_m
    v = np.concatenate(pieces)
    t = np.arange(v.size) / _FINE_HZ
    s = cumulative_trapezoid(v, t, initial=0)
    return t, v, v * _curvature(s, turns)


def _curvature(s: np.ndarray, turns: list[tuple[float, int]]) -> np.ndarray:
    """90° turns (radius 45 m, 20 m clothoids) centred at the given distances."""
    radius, ramp = _TURN_RADIUS_M, _TURN_RAMP_M
    arc = radius * math.pi / 2 - ramp  # length at full curvature so the total turn is 90°
    k0 = 1.0 / radius
    kappa = np.zeros_like(s)
    for centre, sign in turns:
        u = s - (centre - (arc / 2 + ramp))
        kappa += sign * np.where((u >= 0) & (u < ramp), k0 * u / ramp, 0.0)
        kappa += sign * np.where((u >= ramp) & (u < ramp + arc), k0, 0.0)
        kappa += sign * np.where((u >= ramp + arc) & (u < 2 * ramp + arc), k0 * (2 * ramp + arc - u) / ramp, 0.0)
    return kappa


DEFAULT_SEED = 40
"""the seed of the bundled cases (``make bags``) and of every call that names none: one at which the 16 cases
come out as the thesis's did (the baselines over-estimate 15 of them, case 2 the closest at +2 %); which case
the road favours changes with the seed (the README's seed table, ``bench/simseeds.py``)"""

_ROAD_STREAM = 2
"""the cross-slope's own seeded stream (added later than the rest: the other draws stay as they were)"""


def _draws(sc: Scenario, seed: int) -> tuple[np.random.Generator, np.random.Generator, tuple, CarModel,
                                             Mpu6050Unit]:
    """The seeded streams of one case (the drive's, the road cross-slope's), and what comes first from
    them: the route, the car, the unit."""
    rng = np.random.default_rng([seed, sc.case])
    road = np.random.default_rng([seed, sc.case, _ROAD_STREAM])
    route = _route(sc, rng)
    car = CarModel.draw(rng)
    unit = Mpu6050Unit.draw(rng)
    return rng, road, route, car.with_cross_slope(road), unit


def drawn(sc: Scenario | int, seed: int = DEFAULT_SEED) -> tuple[CarModel, Mpu6050Unit]:
    """The car and the unit :func:`simulate` draws for this case and seed (to change one term and keep
    the rest)."""
    _, _, _, car, unit = _draws(scenario(sc) if isinstance(sc, int) else sc, seed)
    return car, unit


def simulate(sc: Scenario | int, rate_hz: float = 100.0, seed: int = DEFAULT_SEED, ideal: bool = False,
             car: CarModel | None = None, unit: Mpu6050Unit | None = None) -> tuple[ImuSeries, GroundTruth]:
    """The IMU recording and ground truth of one case; the same (case, rate, seed) gives the same data.

    ``ideal`` leaves out the car, the road and every sensor error: the exact planar kinematics of a
    level sensor, sampled at the logger's instants. ``car`` and ``unit`` replace the ones the seed
    draws (the rest of the drive stays the same).
    """
    if isinstance(sc, int):
        sc = scenario(sc)
    rng, road, (t_f, v_f, yaw_rate_f), drawn_car, drawn_unit = _draws(sc, seed)
    car, unit = car or drawn_car, unit or drawn_unit
    motion = sensor_motion(car, t_f, v_f, yaw_rate_f, sc.route_m, sc.surface == 'dirt', rng, road, ideal)
    instants, stamps = logger_times(float(t_f[-1]), rate_hz, rng)
    force, rate = motion.specific_force, motion.rate
    if not ideal:
        # the sensor's DLPF, before sampling: no content above it aliases into the samples
        bandwidth = unit.dlpf_hz or dlpf_for_rate(rate_hz)
        force, rate = _dlpf(force, bandwidth), _dlpf(rate, bandwidth)
    accel = np.stack([np.interp(instants, t_f, force[:, k]) for k in range(3)], axis=1)
    gyro = np.stack([np.interp(instants, t_f, rate[:, k]) for k in range(3)], axis=1)
    if ideal:
        return _series(sc, instants, accel, gyro, motion)
    g_code, a_code = sc.range_codes
    accel, gyro = measure(unit, instants, accel, gyro, g_code, a_code, rng, bandwidth)
    return _series(sc, stamps, accel, gyro, motion)


def _dlpf(x: np.ndarray, bandwidth_hz: float) -> np.ndarray:
    """The sensor's low-pass on the fine grid, started settled on the first value (a powered-up
    sensor has been reading gravity for a while)."""
    sos = butter(2, bandwidth_hz, fs=_FINE_HZ, output='sos')
    y, _ = sosfilt(sos, x, axis=0, zi=sosfilt_zi(sos)[:, :, None] * x[0][None, None, :])
    return y


def _series(sc: Scenario, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
            motion: SensorMotion) -> tuple[ImuSeries, GroundTruth]:
    g_code, a_code = sc.range_codes
    imu = ImuSeries(t, accel, gyro, frame_id='imu_link', source=sc.name,
                    accel_range=accel_range(a_code), gyro_range=gyro_range(g_code))
    tt = np.arange(0.0, t[-1], 0.1)
    truth = GroundTruth(tt, np.stack([np.interp(tt, motion.t, motion.x), np.interp(tt, motion.t, motion.y)], axis=1),
                        np.interp(tt, motion.t, motion.horizontal_speed), np.interp(tt, motion.t, motion.yaw))
    return imu, truth
