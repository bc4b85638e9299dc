"""Still-start calibration: gyro bias and accelerometer offset from a still stretch."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .errors import ConfigError
from .types import GRAVITY

__all__ = ['StillCalibration', 'find_still_start', 'is_still_stretch', 'still_calibration']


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


def find_still_start(t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, duration_s: float,
                     accel_std: float, gyro_std: float) -> slice | None:
    """Samples of the first ``duration_s`` if the recording starts still, else None."""
    t = np.asarray(t, dtype=float)
    end = int(np.searchsorted(t, t[0] + duration_s))
    if end < 3:
        return None
    return slice(0, end) if is_still_stretch(accel[:end], gyro[:end], accel_std, gyro_std) else None


def is_still_stretch(accel: np.ndarray, gyro: np.ndarray, accel_std: float, gyro_std: float) -> bool:
    """Still: |accel| spreads less than ``accel_std`` and the gyro axes' spreads less than ``gyro_std``."""
    return bool(np.std(np.linalg.norm(accel, axis=1)) <= accel_std
                and np.linalg.norm(np.std(gyro, axis=0)) <= gyro_std)
