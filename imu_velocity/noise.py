"""Sensor noise from a still recording: overlapping Allan deviation, white noise and bias instability.

For each axis: the angle/velocity random walk N is the Allan deviation on
its -1/2 slope read at τ = 1 s (the density, units/√Hz); the bias
instability B is the flat minimum of the curve divided by 0.664; the bias
random walk the estimator wants is taken as B / √τ_min, τ_min being where
the minimum lies (a first-order Gauss-Markov bias read as a random walk).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ImuVelocityError
from .types import ImuSeries

__all__ = ['AxisNoise', 'NoiseEstimate', 'allan_deviation', 'estimate_noise']


def allan_deviation(x: np.ndarray, rate_hz: float, taus: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of rate samples ``x`` (one axis) at cluster times ``taus`` (s)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if taus is None:
        m = np.unique(np.logspace(0, np.log10(max(n // 9, 1)), 60).astype(int))
    else:
        m = np.unique(np.maximum((np.asarray(taus) * rate_hz).astype(int), 1))
    m = m[m <= (n - 1) // 2]
    theta = np.concatenate([[0.0], np.cumsum(x)]) / rate_hz  # integrated signal
    tau = m / rate_hz
    adev = np.empty(m.size)
    for i, mi in enumerate(m):
        d = theta[2 * mi:] - 2.0 * theta[mi:-mi] + theta[:-2 * mi]
        adev[i] = np.sqrt(np.mean(d * d) / (2.0 * tau[i] ** 2))
    return tau, adev


@dataclass(frozen=True)
class AxisNoise:
    density: float
    bias_instability: float
    bias_random_walk: float
    mean: float


@dataclass(frozen=True)
class NoiseEstimate:
    accel: tuple[AxisNoise, AxisNoise, AxisNoise]
    gyro: tuple[AxisNoise, AxisNoise, AxisNoise]
    duration_s: float
    rate_hz: float

    def estimator_parameters(self, inflate: float = 1.0) -> dict[str, float]:
        """The estimator's noise parameters (the largest axis, times ``inflate`` for road vibration)."""
        return {
            'noise.accel_noise_density': inflate * max(a.density for a in self.accel),
            'noise.gyro_noise_density': inflate * max(g.density for g in self.gyro),
            'noise.accel_bias_random_walk': max(a.bias_random_walk for a in self.accel),
            'noise.gyro_bias_random_walk': max(g.bias_random_walk for g in self.gyro),
        }


def _axis(x: np.ndarray, rate: float) -> AxisNoise:
    tau, adev = allan_deviation(x - x.mean(), rate)
    # white noise: fit adev = N / sqrt(tau) over the short taus, where white noise dominates
    short = tau <= max(tau[0] * 10, min(1.0, tau[-1]))
    density = float(np.exp(np.mean(np.log(adev[short] * np.sqrt(tau[short])))))
    k = int(np.argmin(adev))
    b = float(adev[k] / 0.664)
    return AxisNoise(density, b, b / float(np.sqrt(tau[k])), float(x.mean()))


STILL_BLOCK_S = 1.0
MAX_BLOCK_ACCEL_STD = 0.2
"""m/s²: 1-s means of a standing sensor's acceleration wander less than this (vibration averages out;
driving moves them by a good part of 1 m/s²)"""
MAX_BLOCK_RATE_STD = 0.02
"""rad/s: the same for the rates (a car's turns move them by 0.1 and more)"""


def _check_still(series: ImuSeries) -> None:
    """A recording that moves would give noise parameters of its motion: refuse it, saying why."""
    n = max(int(round(series.rate_hz * STILL_BLOCK_S)), 1)
    blocks = len(series) // n
    if blocks < 3:
        return
    means = [x[:blocks * n].reshape(blocks, n, 3).mean(axis=1).std(axis=0).max() for x in (series.accel, series.gyro)]
    if means[0] > MAX_BLOCK_ACCEL_STD or means[1] > MAX_BLOCK_RATE_STD:
        raise ImuVelocityError(
            f'{series.source or "recording"}: not still: its {STILL_BLOCK_S:g}-s means wander by {means[0]:.3g} m/s^2 '
            f'and {means[1]:.3g} rad/s (std; a standing sensor stays under {MAX_BLOCK_ACCEL_STD:g} and '
            f'{MAX_BLOCK_RATE_STD:g}); the noise parameters need a recording of the sensor standing')


def estimate_noise(series: ImuSeries, min_seconds: float = 20.0) -> NoiseEstimate:
    """Allan deviation of each axis of a still recording (refused when it is short or moves)."""
    if series.duration < min_seconds:
        raise ImuVelocityError(f'{series.source or "recording"}: {series.duration:.1f} s of data; the Allan '
                               f'deviation needs a still recording of at least {min_seconds:.0f} s')
    _check_still(series)
    rate = series.rate_hz
    accel = tuple(_axis(series.accel[:, k], rate) for k in range(3))
    gyro = tuple(_axis(series.gyro[:, k], rate) for k in range(3))
    return NoiseEstimate(accel, gyro, series.duration, rate)
