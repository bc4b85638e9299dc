"""Plain data types shared by every module (no ROS, no rosbags)."""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import InputFormatError, TimestampError

__all__ = [
    'GRAVITY',
    'GroundTruth',
    'ImuSample',
    'ImuSeries',
    'PlanarPath',
    'check_timestamps',
    'out_of_order',
    'split_stamp',
]

GRAVITY = 9.80665
"""Standard gravity, m/s^2 (the scale the MPU-6050 datasheet's 'g' refers to)."""


def split_stamp(t: float) -> tuple[int, int]:
    """Seconds as a ROS time's (sec, nanosec), rounded to the nanosecond."""
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return int(sec), nsec


MAX_STAMP_S = 1e11
"""a stamp past this many seconds (the year 5138) is not a time in seconds (milliseconds, nanoseconds?)"""


def check_timestamps(t: np.ndarray, where: str) -> None:
    """Raise TimestampError unless ``t`` is finite, in seconds and strictly increasing."""
    if t.size and not np.all(np.isfinite(t)):
        index = int(np.flatnonzero(~np.isfinite(t))[0])
        raise TimestampError(f'{where}: timestamp {index} is not finite')
    if t.size and np.max(np.abs(t)) > MAX_STAMP_S:
        index = int(np.argmax(np.abs(t)))
        raise TimestampError(f'{where}: timestamp {index} is {t[index]:.6g}, not a time in seconds (at most '
                             f'{MAX_STAMP_S:g}: milliseconds or nanoseconds?)')
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0])
        kind = 'duplicate' if steps[i] == 0 else 'non-monotonic'
        raise TimestampError(
            f'{where}: {kind} timestamp at sample {i + 1} '
            f'({t[i + 1]:.9f} s after {t[i]:.9f} s); timestamps must strictly increase',
        )


@dataclass(frozen=True)
class ImuSample:
    """One IMU reading: stamp in seconds, body-frame accel (m/s^2, gravity included), gyro (rad/s)."""

    t: float
    accel: np.ndarray
    gyro: np.ndarray
    temperature: float | None = None
    stamp_ns: int | None = None
    """the recorded stamp exactly, in integer nanoseconds, when it came from a bag"""


MAX_ACCEL = 1e4
"""m/s²: no accelerometer reads more (1000 g; the MPU-6050's widest range is 16 g)"""
MAX_RATE = 1e3
"""rad/s: no gyro reads more (57,000 °/s; the MPU-6050's widest range is 2000 °/s)"""


@dataclass(frozen=True)
class ImuSeries:
    """A recording of IMU samples in the REP-103 body frame (x forward, y left, z up)."""

    t: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    frame_id: str = 'imu_link'
    source: str = ''
    accel_range: float | None = None
    """Full-scale accelerometer range in m/s^2 when known (for saturation detection)."""
    gyro_range: float | None = None
    """Full-scale gyro range in rad/s when known."""
    skipped: tuple[str, ...] = ()
    """what reading the recording left out, one line each (say, samples with a NaN reading)"""
    stamp_ns: np.ndarray | None = None
    """the stamps exactly, integer nanoseconds (a bag's header stamps; ``t`` in float seconds is ~0.1 us off
    at today's epoch)"""

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        accel = np.asarray(self.accel, dtype=float).reshape(-1, 3)
        gyro = np.asarray(self.gyro, dtype=float).reshape(-1, 3)
        if not (t.shape[0] == accel.shape[0] == gyro.shape[0]):
            msg = (f'{self.source or "IMU series"}: {t.shape[0]} stamps, {accel.shape[0]} accel '
                   f'and {gyro.shape[0]} gyro rows; all must be equal')
            raise ValueError(msg)
        object.__setattr__(self, 't', t)
        object.__setattr__(self, 'accel', accel)
        object.__setattr__(self, 'gyro', gyro)
        if self.stamp_ns is not None:
            stamp_ns = np.asarray(self.stamp_ns, dtype=np.int64)
            if stamp_ns.shape != t.shape:
                raise ValueError(f'{self.source or "IMU series"}: {stamp_ns.size} exact stamps for {t.size} samples')
            object.__setattr__(self, 'stamp_ns', stamp_ns)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self) > 1 else 0.0

    @property
    def rate_hz(self) -> float:
        return (len(self) - 1) / self.duration if self.duration > 0 else 0.0

    def validate(self) -> None:
        """Check stamps are strictly increasing (raises TimestampError naming the source)."""
        check_timestamps(self.t, self.source or 'IMU series')

    def samples(self):
        for i in range(len(self)):
            yield ImuSample(float(self.t[i]), self.accel[i], self.gyro[i])

    def usable(self, min_samples: int = 1) -> ImuSeries:
        """This series without the samples no IMU gives, each loss said in ``skipped``: a NaN or infinite
        value, an acceleration past :data:`MAX_ACCEL` or a rate past :data:`MAX_RATE`, and stamps out of
        order when they are few (:func:`out_of_order`: damaged stamps, a swapped pair, a repeated message).
        Stamps that go back in a longer run raise TimestampError; InputFormatError when fewer than
        ``min_samples`` are left."""
        where = self.source or 'IMU series'
        bad = ~(np.isfinite(self.t) & np.all(np.isfinite(self.accel), axis=1) & np.all(np.isfinite(self.gyro), axis=1))
        # comparisons, not |values| (an hour at 1 kHz: each (N, 3) copy is 86 MB); a NaN compares false
        wild = ~bad & (_any_beyond(self.accel, MAX_ACCEL) | _any_beyond(self.gyro, MAX_RATE))
        misplaced = np.zeros_like(bad)
        if bad.any() or wild.any():
            kept = np.flatnonzero(~(bad | wild))
            misplaced[kept] = out_of_order(self.t[kept])
        else:
            misplaced = out_of_order(self.t)
        skipped = self.skipped
        for mask, what in ((bad, 'a NaN or infinite value'),
                           (wild, f'a reading past {MAX_ACCEL:g} m/s^2 or {MAX_RATE:g} rad/s'),
                           (misplaced, 'a stamp out of order')):
            if mask.any():
                skipped += (f'{int(mask.sum())} IMU sample(s) with {what} skipped (the first: sample '
                            f'{int(np.flatnonzero(mask)[0])})',)
        series = self
        drop = bad | wild | misplaced
        if drop.any():
            keep = ~drop
            series = replace(self, t=self.t[keep], accel=self.accel[keep], gyro=self.gyro[keep], skipped=skipped,
                             stamp_ns=None if self.stamp_ns is None else self.stamp_ns[keep])
        if len(series) < max(min_samples, 1):
            raise InputFormatError(f'{where}: {len(series)} usable IMU samples of {len(self)}; at least '
                                   f'{max(min_samples, 1)} needed')
        series.validate()
        return series


def _any_beyond(values: np.ndarray, limit: float) -> np.ndarray:
    """Per row, whether any value lies beyond +-``limit``."""
    return np.any(values > limit, axis=1) | np.any(values < -limit, axis=1)


MAX_OUT_OF_ORDER = 0.01
"""the largest share of a recording's samples that :func:`out_of_order` leaves out"""


def out_of_order(t: np.ndarray) -> np.ndarray:
    """The fewest samples whose removal leaves the stamps strictly increasing (the complement of their
    longest increasing subsequence), when they are at most :data:`MAX_OUT_OF_ORDER` of them: what damaged
    stamps, a swapped pair or a repeated message cost. More than that is not damage (two recordings
    joined, a clock set back): nothing is marked and the stamp check says where they go back."""
    out = np.zeros(t.shape, dtype=bool)
    if t.size < 2 or np.all(np.diff(t) > 0):
        return out
    tails: list[float] = []
    tail_index: list[int] = []
    previous = np.full(t.size, -1, dtype=np.int64)
    for i, value in enumerate(t.tolist()):
        k = bisect.bisect_left(tails, value)
        if k == len(tails):
            tails.append(value)
            tail_index.append(i)
        else:
            tails[k] = value
            tail_index[k] = i
        previous[i] = tail_index[k - 1] if k else -1
    if t.size - len(tails) > MAX_OUT_OF_ORDER * t.size:
        return out
    out[:] = True
    i = tail_index[-1]
    while i >= 0:
        out[i] = False
        i = int(previous[i])
    return out


@dataclass(frozen=True)
class GroundTruth:
    """Reference trajectory: stamps (s), planar position (m, odom frame), ground speed (m/s), yaw (rad)."""

    t: np.ndarray
    xy: np.ndarray
    speed: np.ndarray | None = None
    yaw: np.ndarray | None = None
    distance_m: float | None = None
    """Known route length, when only that is known (``--truth-distance``)."""
    notes: tuple[str, ...] = ()
    """what reading it left out (messages of a damaged file), one line each"""

    @property
    def has_path(self) -> bool:
        return self.t.size > 1

    def __post_init__(self) -> None:
        if self.distance_m is not None and not (math.isfinite(self.distance_m) and self.distance_m > 0):
            raise InputFormatError(f'truth distance {self.distance_m!r} m: expected a positive number of metres')

    @property
    def distance(self) -> float:
        """Distance travelled: the given route length, else the speed integral, else the path length."""
        if self.distance_m is not None:
            return float(self.distance_m)
        if self.speed is not None and self.t.size > 1:
            return float(np.trapezoid(self.speed, self.t))
        return path_length(self.xy)

    @property
    def end_xy(self) -> np.ndarray | None:
        return self.xy[-1] - self.xy[0] if self.has_path else None


def path_length(xy: np.ndarray) -> float:
    if len(xy) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))


@dataclass
class PlanarPath:
    """A method's 2-D dead-reckoning result at the IMU sample times."""

    method: str
    t: np.ndarray
    xy: np.ndarray
    velocity: np.ndarray
    heading: np.ndarray
    accel_filtered: np.ndarray | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def distance(self) -> float:
        """Distance travelled as an odometer counts it: the time integral of the horizontal speed.

        (The summed length of the position samples would also count the
        sample-to-sample jitter a filter's corrections put into its positions.)
        """
        if self.t.size < 2:
            return 0.0
        return float(np.trapezoid(self.speed, self.t))

    @property
    def speed(self) -> np.ndarray:
        return np.hypot(self.velocity[:, 0], self.velocity[:, 1])


__all__ += ['path_length']
