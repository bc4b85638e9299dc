"""Still-start calibration: gyro bias and accelerometer offset from a still stretch."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from .config import StillConfig
from .errors import ConfigError
from .kernels import accumulate_moments
from .standstill import MEAN_SIGMAS, NoiseFloor, mean_threshold, spread_threshold, strict_spread_threshold
from .types import GRAVITY

__all__ = ['RunningMoments', 'StillCalibration', 'StillStretch', 'find_still_start', 'is_still_stretch',
           'still_calibration']


@dataclass(frozen=True)
class StillCalibration:
    """Offsets to subtract from readings: ``accel - accel_offset``, ``gyro - gyro_bias``.

    The accelerometer offset keeps gravity on the vertical axis: a still,
    level sensor reads (0, 0, +g) after it is removed.
    """

    gyro_bias: np.ndarray
    accel_offset: np.ndarray
    samples: int = 0

    def apply(self, accel: np.ndarray, gyro: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return accel - self.accel_offset, gyro - self.gyro_bias

    def save(self, path: str | Path) -> None:
        data = {'gyro_bias_rad_s': [float(v) for v in self.gyro_bias],
                'accel_offset_m_s2': [float(v) for v in self.accel_offset],
                'samples': int(self.samples)}
        path = Path(path)
        tmp = path.with_name(path.name + '.tmp')
        tmp.write_text(yaml.safe_dump(data, sort_keys=False))
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> StillCalibration:
        try:
            data = yaml.safe_load(Path(path).read_text())
            gyro = np.asarray(data['gyro_bias_rad_s'], dtype=float)
            accel = np.asarray(data['accel_offset_m_s2'], dtype=float)
        except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f'{path}: not a calibration file (expected gyro_bias_rad_s and '
                              f'accel_offset_m_s2, three numbers each): {exc}') from exc
        if gyro.shape != (3,) or accel.shape != (3,):
            raise ConfigError(f'{path}: gyro_bias_rad_s and accel_offset_m_s2 must hold three numbers each')
        return cls(gyro, accel, int(data.get('samples', 0)))


def still_calibration(accel: np.ndarray, gyro: np.ndarray) -> StillCalibration:
    accel = np.asarray(accel, dtype=float).reshape(-1, 3)
    gyro = np.asarray(gyro, dtype=float).reshape(-1, 3)
    offset = accel.mean(axis=0) - np.array([0.0, 0.0, GRAVITY])
    return StillCalibration(gyro.mean(axis=0), offset, accel.shape[0])


class RunningMoments:
    """Running mean and variance of the rows [accel xyz, gyro xyz, |accel|] of a stretch of samples."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.n = 0
        self.t0 = 0.0
        self.t1 = 0.0
        self._sum = np.zeros(7)
        self._sq = np.zeros(7)

    def add(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
        if self.n == 0:
            self.t0 = t
        self.t1 = t
        self.n += 1
        accumulate_moments(self._sum, self._sq, accel, gyro)

    def merge(self, other: RunningMoments) -> None:
        if other.n == 0:
            return
        if self.n == 0:
            self.t0 = other.t0
        self.t1 = other.t1
        self.n += other.n
        self._sum += other._sum
        self._sq += other._sq

    @property
    def span(self) -> float:
        return self.t1 - self.t0 if self.n else 0.0

    @property
    def mean(self) -> np.ndarray:
        return self._sum / max(self.n, 1)

    @property
    def var(self) -> np.ndarray:
        m = self.mean
        return np.maximum(self._sq / max(self.n, 1) - m * m, 0.0)

    @property
    def norm_std(self) -> float:
        """Std of |accel| (the spread the standstill tests weigh), m/s²."""
        return math.sqrt(float(self.var[6]))


class StillStretch:
    """Finds a still stretch sample by sample, in blocks of the detector window.

    A block joins the stretch when its mean gyro and mean accelerometer
    readings agree with the stretch's to within ``gyro_rate`` (rad/s) and
    ``linear_accel`` (m/s^2), and the stretch with it still spreads less
    than ``accel_std`` in |accel|; otherwise the stretch starts over from the
    block (all thresholds from ``config``). Comparing block means, not single
    samples, lets a noisy sensor on an idling engine count as still while a
    pull-away or a slow turn does not; pooling the spread over the stretch
    keeps one block of engine shake from breaking it.

    On a noisy sensor the thresholds follow the noise (:mod:`imu_velocity.standstill`): looking for
    the still start (``start``), nothing is known yet, so the stretch may shake up to
    ``max_vibration`` and block means may differ by what their own spread allows; once a still start
    has given a :attr:`floor`, blocks are as long as the still detector's window and the tests are
    against that floor. With neither (a start that was not still), the thresholds are the configured ones.
    """

    def __init__(self, config: StillConfig, floor: NoiseFloor | None = None, start: bool = False,
                 strict: bool = False) -> None:
        self.config = config
        self.floor = floor
        """the noise floor a still start showed"""
        self.start = start
        self.strict = strict
        """a standstill beyond doubt: shaking less than the floor itself (:func:`strict_spread_threshold`),
        with no configured minimum; noiseless (simulated) samples are no evidence"""
        self.stretch = RunningMoments()
        self.block_means = RunningMoments()
        """the means of the stretch's blocks (their spread is the noise of a window mean)"""
        self._block = RunningMoments()
        self.broken = 0
        """how many times the stretch started over"""
        self.moved_off = False
        """whether it last started over on a block whose means moved away (not on a shake)"""

    def reset(self) -> None:
        self.stretch.reset()
        self.block_means.reset()
        self._block.reset()
        self.broken = 0

    def still_span(self, gyro_bias: np.ndarray, rate_tolerance: float) -> float:
        """How long the stretch has stood, s; 0 if its mean rate is further than ``rate_tolerance`` (rad/s)
        from ``gyro_bias``: a steady turn, not a standstill."""
        stretch = self.stretch
        if stretch.n == 0:
            return 0.0
        turning = float(np.linalg.norm(stretch.mean[3:6] - gyro_bias)) > rate_tolerance
        return 0.0 if turning else stretch.span

    @property
    def block_s(self) -> float:
        return self.config.window_s if self.floor is None else self.floor.window_s(self.config)

    def noise_floor(self) -> NoiseFloor:
        """The stretch's noise, as the still detector will use it."""
        blocks = self.block_means
        block_samples = self.stretch.n / max(blocks.n, 1)
        return NoiseFloor.from_moments(self.stretch.var, blocks.var if blocks.n >= 4 else None, block_samples,
                                       self.block_s, self.stretch.n)

    def add(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
        block = self._block
        block.add(t, accel, gyro)
        if block.span < self.block_s:
            return
        agrees = bool(self.stretch.n) and self._agrees(block)
        if agrees:
            self.stretch.merge(block)
            if self._quiet(self.stretch):
                self._add_block_mean(block)
                block.reset()
                return
        self.moved_off = bool(self.stretch.n) and not agrees
        self.broken += int(self.stretch.n > 0 or not self._quiet(block))
        self.stretch.reset()
        self.block_means.reset()
        if self._quiet(block):
            self.stretch.merge(block)
            self._add_block_mean(block)
        block.reset()

    def _add_block_mean(self, block: RunningMoments) -> None:
        mean = block.mean
        self.block_means.add(block.t1, mean[0:3], mean[3:6])

    def _quiet(self, moments: RunningMoments) -> bool:
        c = self.config
        if self.strict:
            return moments.norm_std < strict_spread_threshold(c.accel_std, self.floor, moments.n)
        if self.floor is not None:
            limit = spread_threshold(c.accel_std, self.floor, moments.n)
        else:
            limit = max(c.accel_std, c.max_vibration) if self.start else c.accel_std
        return moments.norm_std <= limit

    def _agrees(self, block: RunningMoments) -> bool:
        """Block and stretch means agree to within the configured thresholds or what the noise allows."""
        c = self.config
        stretch = self.stretch
        d = block.mean - stretch.mean
        if self.floor is not None:
            scale = math.sqrt(1.0 + block.n / max(stretch.n, 1))
            gyro_error = self.floor.mean_error(self.floor.gyro_block_norm, block.span) * scale
            accel_error = self.floor.mean_error(self.floor.accel_block_norm, block.span) * scale
        elif self.start:
            # the standard error of the difference of two means, from their own spreads; the gyro may
            # loosen only so far (a turn must not pass for an idling engine)
            spread = np.sqrt(block.var / max(block.n, 1) + stretch.var / max(stretch.n, 1))
            gyro_error = min(float(np.linalg.norm(spread[3:6])), c.gyro_rate / MEAN_SIGMAS * 2.0)
            accel_error = float(np.linalg.norm(spread[0:3]))
        else:
            gyro_error = accel_error = 0.0
        return (float(np.linalg.norm(d[3:6])) <= mean_threshold(c.gyro_rate, gyro_error)
                and float(np.linalg.norm(d[0:3])) <= mean_threshold(c.linear_accel, accel_error))


def find_still_start(t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, duration_s: float,
                     config: StillConfig) -> slice | None:
    """Samples of the first ``duration_s`` if the recording starts still (see :class:`StillStretch`), else None."""
    t = np.asarray(t, dtype=float)
    end = int(np.searchsorted(t, t[0] + duration_s))
    if end < 3:
        return None
    return slice(0, end) if is_still_stretch(t[:end], accel[:end], gyro[:end], config) else None


def is_still_stretch(t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, config: StillConfig) -> bool:
    """Whether these samples are one still stretch, block means agreeing (:class:`StillStretch`)."""
    span = float(t[-1] - t[0]) if len(t) else 0.0
    finder = StillStretch(replace(config, window_s=min(config.window_s, span)), start=True)
    for i in range(len(t)):
        finder.add(float(t[i]), accel[i], gyro[i])
    return finder.broken == 0 and finder.stretch.n > 0
