"""Compile (or load from numba's cache) everything the filter runs per sample, before the first sample.

The per-sample path is compiled by numba on its first call and cached beside the sources; a fresh install
takes a few minutes to compile it once (``make venv`` does it), a cached start under a second. The
estimator node calls :func:`warm_up` before it subscribes, so its first samples never wait for the
compiler. ``python -m imu_velocity.warm_up`` does it from the shell. ROS-free.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from .config import ClockConfig, EstimatorConfig
from .sample_clock import SampleClock
from .smoothing import StopSmoother, smooth_samples
from .strapdown import StrapdownEstimator
from .types import GRAVITY

__all__ = ['warm_up']


def _drive(n: int = 700) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A still start, a pull-away and a stop at 100 Hz."""
    t = np.arange(n) * 0.01
    accel = np.zeros((n, 3))
    accel[:, 2] = GRAVITY
    accel[250:300, 0] = 1.0
    accel[300:350, 0] = -1.0
    return t, accel, np.zeros((n, 3))


def warm_up() -> None:
    """Every compiled entry point once: the sample clock, the filter batched and sample by sample, an aiding
    update, the smoother batched and live."""
    t, accel, gyro = _drive()
    SampleClock(ClockConfig()).run(t)
    SampleClock(ClockConfig()).add(0.0)
    est = StrapdownEstimator()
    est.run(t[:300], accel[:300], gyro[:300])
    for i in range(300, 400):
        est.update(float(t[i]), accel[i], gyro[i])
    est.update_speed(1.0)
    smooth_samples(t, accel, gyro, EstimatorConfig())
    live = StopSmoother(EstimatorConfig())
    for i in range(t.size):
        live.add(float(t[i]), accel[i], gyro[i])


if __name__ == '__main__':
    start = time.perf_counter()
    warm_up()
    print(f'imu_velocity: the compiled filter is ready ({time.perf_counter() - start:.1f} s)', file=sys.stderr)
