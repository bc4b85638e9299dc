"""Samples written to disk as they come, so a process killed mid-drive loses none of its input.

One CSV file per recording (``live.csv``, then ``live-2.csv`` after a backward time jump, ...), in the
layout ``imu-velocity compare`` reads (:func:`imu_velocity.importers.read_csv`), each value exact
(17 significant digits). The owner calls :meth:`SampleLog.flush` now and then (the comparison node:
every second). ROS-free.
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

import numpy as np

from .errors import ImuVelocityError
from .importers import CSV_COLUMNS

__all__ = ['SampleLog']


class SampleLog:
    def __init__(self, folder: Path) -> None:
        """Opens the first recording's file at once: a folder that cannot be written is said at start."""
        self.folder = Path(folder)
        self._files: dict[int, TextIO] = {}
        self._open(0)

    @staticmethod
    def part_name(part: int) -> str:
        """The name of recording ``part`` (0, 1, ...): ``live``, ``live-2``, ..."""
        return 'live' if part == 0 else f'live-{part + 1}'

    def path(self, part: int) -> Path:
        return self.folder / f'{self.part_name(part)}.csv'

    def add(self, part: int, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
        f = self._files.get(part) or self._open(part)
        f.write(','.join(f'{v:.17g}' for v in (t, *accel, *gyro)) + '\n')

    def _open(self, part: int) -> TextIO:
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            f = self.path(part).open('w')
        except OSError as exc:
            raise ImuVelocityError(f'{self.path(part)}: cannot log the samples there: {exc}') from exc
        f.write(','.join(CSV_COLUMNS) + '\n')
        self._files[part] = f
        return f

    def flush(self) -> None:
        for f in self._files.values():
            f.flush()

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files.clear()
