"""Still-start calibration: gyro bias and accelerometer offset from a still stretch."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from .config import StillConfig
from .errors import ConfigError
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
        row = np.empty(7)
        row[0:3] = accel
        row[3:6] = gyro
        row[6] = math.sqrt(float(accel @ accel))
        self.n += 1
        self._sum += row
        self._sq += row * row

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


class StillStretch:
    """Finds a still stretch sample by sample, in blocks of ``window_s``.

    A block joins the stretch when its mean gyro and mean accelerometer
    readings agree with the stretch's to within ``gyro_rate`` (rad/s) and
    ``linear_accel`` (m/s^2), and the stretch with it still spreads less
    than ``accel_std`` in |accel|; otherwise the stretch starts over from the
    block (all thresholds from ``config``). Comparing block means, not single
    samples, lets a noisy sensor on an idling engine count as still while a
    pull-away or a slow turn does not; pooling the spread over the stretch
    keeps one block of engine shake from breaking it.
    """

    def __init__(self, config: StillConfig) -> None:
        self.config = config
        self.stretch = RunningMoments()
        self._block = RunningMoments()
        self.broken = 0
        """how many times the stretch started over"""

    def reset(self) -> None:
        self.stretch.reset()
        self._block.reset()
        self.broken = 0

    def add(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
        block = self._block
        block.add(t, accel, gyro)
        if block.span < self.config.window_s:
            return
        if self.stretch.n and self._agrees(block):
            self.stretch.merge(block)
            if self._quiet(self.stretch):
                block.reset()
                return
        self.broken += int(self.stretch.n > 0 or not self._quiet(block))
        self.stretch.reset()
        if self._quiet(block):
            self.stretch.merge(block)
        block.reset()

    def _quiet(self, moments: RunningMoments) -> bool:
        return math.sqrt(float(moments.var[6])) <= self.config.accel_std

    def _agrees(self, block: RunningMoments) -> bool:
        d = block.mean - self.stretch.mean
        return (float(np.linalg.norm(d[3:6])) <= self.config.gyro_rate
                and float(np.linalg.norm(d[0:3])) <= self.config.linear_accel)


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
    finder = StillStretch(replace(config, window_s=min(config.window_s, span)))
    for i in range(len(t)):
        finder.add(float(t[i]), accel[i], gyro[i])
    return finder.broken == 0 and finder.stretch.n > 0
