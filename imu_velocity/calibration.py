"""Still-start calibration: gyro bias and accelerometer offset from a still stretch."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from .config import StillConfig
from .errors import ConfigError
from .filter_layout import pack_still
from .standstill import NoiseFloor, packed_floor
from .standstill_kernels import (BLOCK, BLOCK_MEANS, BROKEN, MOMENTS_SIZE, MOVED_OFF, STRETCH,
                                 STRETCH_SIZE, moments_add, moments_merge, moments_norm_std, moments_reset,
                                 moments_span, stretch_add, stretch_flush, stretch_reset,
                                 stretch_still_span)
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
    """Running mean and variance of the rows [accel xyz, gyro xyz, |accel|] of a stretch of samples.

    Its state is :data:`~imu_velocity.standstill_kernels.MOMENTS_SIZE` values of ``state`` from
    ``offset`` (its own array by default; a still stretch's, or a filter's, when it is a part of one), changed
    by the compiled functions of :mod:`imu_velocity.standstill_kernels`."""

    def __init__(self, state: np.ndarray | None = None, offset: int = 0) -> None:
        self.state = np.zeros(MOMENTS_SIZE) if state is None else state
        self.offset = offset

    def reset(self) -> None:
        moments_reset(self.state, self.offset)

    def add(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
        moments_add(self.state, self.offset, float(t), np.asarray(accel, dtype=float), np.asarray(gyro, dtype=float))

    def merge(self, other: RunningMoments) -> None:
        moments_merge(self.state, self.offset, other.state, other.offset)

    @property
    def _values(self) -> np.ndarray:
        return self.state[self.offset:self.offset + MOMENTS_SIZE]

    @property
    def n(self) -> int:
        return int(self.state[self.offset])

    @property
    def t0(self) -> float:
        return float(self.state[self.offset + 1])

    @property
    def t1(self) -> float:
        return float(self.state[self.offset + 2])

    @property
    def span(self) -> float:
        return float(moments_span(self.state, self.offset))

    @property
    def mean(self) -> np.ndarray:
        return self._values[3:10] / max(self.n, 1)

    @property
    def var(self) -> np.ndarray:
        m = self.mean
        return np.maximum(self._values[10:17] / max(self.n, 1) - m * m, 0.0)

    @property
    def norm_std(self) -> float:
        """Std of |accel| (the spread the standstill tests weigh), m/s²."""
        return float(moments_norm_std(self.state, self.offset))

    def __deepcopy__(self, memo: dict) -> RunningMoments:
        return RunningMoments(self._values.copy())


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

    The work is :func:`~imu_velocity.standstill_kernels.stretch_add` (compiled) on ``state``
    (:data:`~imu_velocity.standstill_kernels.STRETCH_SIZE` values: its own, or a filter's).
    """

    def __init__(self, config: StillConfig, floor: NoiseFloor | None = None, start: bool = False,
                 strict: bool = False, state: np.ndarray | None = None) -> None:
        self.config = config
        self.floor = floor
        """the noise floor a still start showed"""
        self.start = start
        self.strict = strict
        """a standstill beyond doubt: shaking less than the floor itself (:func:`strict_spread_threshold`),
        with no configured minimum; noiseless (simulated) samples are no evidence"""
        self.state = np.zeros(STRETCH_SIZE) if state is None else state
        self.stretch = RunningMoments(self.state, STRETCH)
        self.block_means = RunningMoments(self.state, BLOCK_MEANS)
        """the means of the stretch's blocks (their spread is the noise of a window mean)"""
        self._block = RunningMoments(self.state, BLOCK)

    @property
    def broken(self) -> int:
        """how many times the stretch started over"""
        return int(self.state[BROKEN])

    @property
    def moved_off(self) -> bool:
        """whether it last started over on a block whose means moved away (not on a shake)"""
        return bool(self.state[MOVED_OFF])

    def reset(self) -> None:
        stretch_reset(self.state)

    def still_span(self, gyro_bias: np.ndarray, rate_tolerance: float) -> float:
        """How long the stretch has stood, s; 0 if its mean rate is further than ``rate_tolerance`` (rad/s)
        from ``gyro_bias``: a steady turn, not a standstill."""
        return float(stretch_still_span(self.state, np.asarray(gyro_bias, dtype=float), float(rate_tolerance)))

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
        floor = self.floor
        stretch_add(self.state, pack_still(self.config), floor is not None,
                    packed_floor(floor), self.start, self.strict, float(t),
                    np.asarray(accel, dtype=float), np.asarray(gyro, dtype=float))

    def flush(self) -> None:
        """The samples have ended: the open block is judged as it is (at least half a block of them)."""
        floor = self.floor
        stretch_flush(self.state, pack_still(self.config), floor is not None, packed_floor(floor), self.start,
                      self.strict)

    def __deepcopy__(self, memo: dict) -> StillStretch:
        return StillStretch(self.config, self.floor, self.start, self.strict, self.state.copy())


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
