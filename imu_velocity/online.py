"""Sample-by-sample versions of the baselines, for live display (ROS-free).

Trapezoidal integration is naturally incremental. The repeated-triangles
area of each new interval is computed as the thesis does; the midpoint
placement and pchip re-sampling need the samples after it, so live values
are the cumulative areas at the interval ends (the offline report applies
the full method).
"""

from __future__ import annotations

import numpy as np

from .calibration import is_still_stretch, still_calibration
from .config import StillConfig
from .integration import TriangleArea, interval_triangle_areas
from .rotation import rotate_planar

__all__ = ['OnlineDeadReckoning']


class OnlineDeadReckoning:
    def __init__(self, method: str, calibration_s: float = 2.0, triangle_points: int = 10,
                 triangle_area: str = 'signed', still: StillConfig | None = None) -> None:
        if method not in ('trapezoidal', 'triangles'):
            raise ValueError(f'online method must be trapezoidal or triangles, got {method!r}')
        self.method = method
        self.calibration_s = calibration_s
        self.configure(triangle_points, triangle_area)
        self.still = still or StillConfig()
        self.reset()

    def configure(self, triangle_points: int, triangle_area: str) -> None:
        """The repeated-triangles settings, from the next sample on."""
        self.n = triangle_points
        self.area = TriangleArea(triangle_area)

    def reset(self) -> None:
        self.offsets: tuple[np.ndarray, np.ndarray] | None = None
        self._calib: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.prev: tuple[float, np.ndarray, float, np.ndarray] | None = None
        self.heading = 0.0
        self.yaw_rate = 0.0
        """the bias-corrected z rate of the last sample, rad/s"""
        self.velocity = np.zeros(2)
        self.xy = np.zeros(2)

    def _step(self, t0: float, t1: float, y0: np.ndarray, y1: np.ndarray) -> np.ndarray:
        if self.method == 'trapezoidal':
            return 0.5 * (y0 + y1) * (t1 - t0)
        # the thesis routine wants 3 samples: pad with a repeat and keep the first interval's area
        return interval_triangle_areas(np.array([t0, t1, t1 + (t1 - t0)]), np.stack([y0, y1, y1]),
                                       self.n, self.area)[0]

    def update(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """(xy, heading, ground velocity) after this sample."""
        if self.offsets is None:
            self._calib.append((t, accel, gyro))
            if t - self._calib[0][0] < self.calibration_s:
                return self.xy, self.heading, self.velocity
            t_calib = np.array([c[0] for c in self._calib])
            a = np.array([c[1] for c in self._calib])
            g = np.array([c[2] for c in self._calib])
            still = is_still_stretch(t_calib, a, g, self.still)
            cal = still_calibration(a, g) if still else None
            self.offsets = (cal.accel_offset, cal.gyro_bias) if cal else (np.zeros(3), np.zeros(3))
            self._calib = []
        accel = accel - self.offsets[0]
        gyro = gyro - self.offsets[1]
        self.yaw_rate = float(gyro[2])
        if self.prev is None:
            self.prev = (t, accel, float(gyro[2]), self._ground(accel))
            return self.xy, self.heading, self.velocity
        t0, _, g0, a0 = self.prev
        self.heading += float(self._step(t0, t, np.array([g0]), np.array([gyro[2]]))[0])
        a1 = self._ground(accel)
        v0 = self.velocity.copy()
        self.velocity = self.velocity + self._step(t0, t, a0, a1)
        self.xy = self.xy + self._step(t0, t, v0, self.velocity)
        self.prev = (t, accel, float(gyro[2]), a1)
        return self.xy, self.heading, self.velocity

    def _ground(self, accel: np.ndarray) -> np.ndarray:
        return rotate_planar(self.heading, accel[0:2])
