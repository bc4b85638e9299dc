"""The thesis's per-axis Kalman filter (Listings A.2/A.3) on top of filterpy.

State ``x = [a, v, p]`` per axis, measurement the acceleration sample. Each
step uses that sample's own Δt: ``A``, ``Q`` and ``R`` are rebuilt from it.
``thesis_noise=True`` adds the listing's random ``w`` and ``v`` draws from a
seeded generator; the default is the deterministic filter (w = v = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import IntegrationInputError

__all__ = ['AxisKalman', 'ThesisKalmanConfig', 'filter_axes', 'filter_axes_reference', 'thesis_sigma']

THESIS_ACCEL_NOISE = 400e-6 * 9.81
"""400 µg/√Hz with the thesis's g = 9.81 (Listing A.2: vvar = 400*9.81*1e-6*sqrt(dT))."""


def thesis_sigma(dt: float, density: float = THESIS_ACCEL_NOISE) -> float:
    return density * np.sqrt(dt)


@dataclass
class ThesisKalmanConfig:
    accel_noise_density: float = THESIS_ACCEL_NOISE
    thesis_noise: bool = False
    seed: int = 0
    max_dt: float = 0.5
    """Δt above this (a gap) is clamped to it, as no model holds across a gap."""


class AxisKalman:
    """One axis of the thesis filter; public ``x``, ``P``, ``Q``, ``R`` as in filterpy."""

    def __init__(self, config: ThesisKalmanConfig | None = None,
                 rng: np.random.Generator | None = None) -> None:
        from filterpy.kalman import KalmanFilter  # the reference only: filterpy imports scipy.stats (0.3 s)

        self.config = config or ThesisKalmanConfig()
        self.kf = KalmanFilter(dim_x=3, dim_z=1)
        self.kf.H = np.array([[1.0, 0.0, 0.0]])
        self.kf.P = np.eye(3)
        self.rng = rng if rng is not None else np.random.default_rng(self.config.seed)

    @property
    def x(self) -> np.ndarray:
        return self.kf.x[:, 0]

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - filterpy naming
        return self.kf.P

    @property
    def Q(self) -> np.ndarray:  # noqa: N802
        return self.kf.Q

    @property
    def R(self) -> np.ndarray:  # noqa: N802
        return self.kf.R

    def step(self, z: float, dt: float | None) -> np.ndarray:
        """Predict over ``dt`` then update with acceleration ``z``; returns [a, v, p].

        ``dt=None`` (the first sample) updates without predicting, so the
        state refers to that sample's own time.
        """
        if dt is None:
            self.kf.R = np.array([[thesis_sigma(1e-2, self.config.accel_noise_density) ** 2]])
            self.kf.update(np.array([[z]]))
            return self.x.copy()
        if not dt > 0:
            raise IntegrationInputError(f'dt must be positive, got {dt}')
        dt = min(dt, self.config.max_dt)
        sigma = thesis_sigma(dt, self.config.accel_noise_density)
        w_sigma = np.array([[sigma], [sigma * dt], [sigma * dt * dt / 2.0]])
        kf = self.kf
        kf.F = np.array([[1.0, 0.0, 0.0], [dt, 1.0, 0.0], [dt * dt / 2.0, dt, 1.0]])
        kf.Q = (w_sigma @ w_sigma.T) * dt
        kf.R = np.array([[sigma * sigma]])
        kf.predict()
        v = 0.0
        if self.config.thesis_noise:
            kf.x = kf.x + self.rng.standard_normal((3, 1)) * w_sigma
            v = self.rng.standard_normal() * sigma
        kf.update(np.array([[z - v]]))
        return self.x.copy()


def filter_axes(t: np.ndarray, accel: np.ndarray,
                config: ThesisKalmanConfig | None = None) -> np.ndarray:
    """Run an independent filter per column of ``accel``; returns (N, axes, 3) of [a, v, p].

    x₀ = 0 and P₀ = I as in the thesis; the first sample is an update only,
    every later one predicts over its own Δt first. The compiled loop
    (:func:`imu_velocity.kernels.thesis_kalman_axes`); :func:`filter_axes_reference` is the same
    filter, sample by sample on filterpy.
    """
    from .kernels import thesis_kalman_axes

    config = config or ThesisKalmanConfig()
    accel = np.asarray(accel, dtype=float)
    if accel.ndim == 1:
        accel = accel[:, None]
    t = np.asarray(t, dtype=float)
    dt = np.concatenate([[0.0], np.diff(t)])
    bad = np.flatnonzero(~(dt[1:] > 0))
    if bad.size:
        raise IntegrationInputError(f'dt must be positive, got {dt[bad[0] + 1]}')
    if config.thesis_noise:
        # the reference's order of draws: per sample, per axis, w (3) then v
        noise = np.random.default_rng(config.seed).standard_normal((max(accel.shape[0] - 1, 0), accel.shape[1], 4))
        noise = np.concatenate([np.zeros((1, accel.shape[1], 4)), noise]) if accel.shape[0] else noise
    else:
        noise = np.zeros((0, 0, 4))
    return thesis_kalman_axes(dt, np.ascontiguousarray(accel), noise, config.accel_noise_density,
                              thesis_sigma(1e-2, config.accel_noise_density), config.max_dt)


def filter_axes_reference(t: np.ndarray, accel: np.ndarray,
                          config: ThesisKalmanConfig | None = None) -> np.ndarray:
    """:func:`filter_axes` one :class:`AxisKalman` (filterpy) step at a time: the readable reference."""
    config = config or ThesisKalmanConfig()
    accel = np.asarray(accel, dtype=float)
    if accel.ndim == 1:
        accel = accel[:, None]
    rng = np.random.default_rng(config.seed)
    filters = [AxisKalman(config, rng) for _ in range(accel.shape[1])]
    dts = [None, *np.diff(np.asarray(t, dtype=float)).tolist()]
    out = np.empty((accel.shape[0], accel.shape[1], 3))
    for i, dt in enumerate(dts):
        for j, kf in enumerate(filters):
            out[i, j] = kf.step(float(accel[i, j]), dt)
    return out
