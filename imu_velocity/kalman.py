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

__all__ = ['AxisKalman', 'RunningThesisKalman', 'ThesisKalmanConfig', 'filter_axes', 'filter_axes_reference',
           'thesis_sigma']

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


class RunningThesisKalman:
    """:func:`filter_axes` fed consecutive blocks of samples (:meth:`feed`): each axis's state, covariance
    and the noise draws carried from one block to the next, so the blocks give the numbers of one call."""

    def __init__(self, config: ThesisKalmanConfig | None = None) -> None:
        self.config = config or ThesisKalmanConfig()
        self._x: np.ndarray | None = None
        self._p: np.ndarray | None = None
        self._last_t: float | None = None
        self._rng = np.random.default_rng(self.config.seed) if self.config.thesis_noise else None

    def feed(self, t: np.ndarray, accel: np.ndarray) -> np.ndarray:
        """The next samples (times ``t``, accelerations (N,) or (N, axes)); their (N, axes, 3) [a, v, p]."""
        from .kernels import thesis_kalman_axes

        c = self.config
        accel = np.asarray(accel, dtype=float)
        if accel.ndim == 1:
            accel = accel[:, None]
        t = np.asarray(t, dtype=float)
        first = self._last_t is None
        if first:
            self._x = np.zeros((accel.shape[1], 3))
            self._p = np.repeat(np.eye(3)[None], accel.shape[1], axis=0)
        if not t.size:
            return np.zeros((0, accel.shape[1], 3))
        dt = np.diff(t, prepend=t[0] if first else self._last_t)
        bad = np.flatnonzero(~(dt[1 if first else 0:] > 0))
        if bad.size:
            raise IntegrationInputError(f'dt must be positive, got {dt[bad[0] + (1 if first else 0)]}')
        if self._rng is not None:
            # the reference's order of draws: per sample, per axis, w (3) then v; none for the first sample
            noise = self._rng.standard_normal((t.size - (1 if first else 0), accel.shape[1], 4))
            noise = np.concatenate([np.zeros((1, accel.shape[1], 4)), noise]) if first else noise
        else:
            noise = np.zeros((0, 0, 4))
        self._last_t = float(t[-1])
        return thesis_kalman_axes(dt, np.ascontiguousarray(accel), noise, c.accel_noise_density,
                                  thesis_sigma(1e-2, c.accel_noise_density), c.max_dt, self._x, self._p, first)


def filter_axes(t: np.ndarray, accel: np.ndarray,
                config: ThesisKalmanConfig | None = None) -> np.ndarray:
    """Run an independent filter per column of ``accel``; returns (N, axes, 3) of [a, v, p].

    x₀ = 0 and P₀ = I as in the thesis; the first sample is an update only,
    every later one predicts over its own Δt first. The compiled loop
    (:func:`imu_velocity.kernels.thesis_kalman_axes`, :class:`RunningThesisKalman`); :func:`filter_axes_reference`
    is the same filter, sample by sample on filterpy.
    """
    return RunningThesisKalman(config).feed(t, accel)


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
