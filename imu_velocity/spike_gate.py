"""Spike clipping of accelerometer samples (the thesis's potholes), ahead of the strapdown filter."""

from __future__ import annotations

import numpy as np

from .config import GatingConfig
from .strapdown_kernels import clip_spike

__all__ = ['SpikeGate']


class SpikeGate:
    """Clips accelerometer samples far outside a running mean ± k running std.

    The test is a per-axis distance of the sample from a fast running mean,
    in units of a slowly learnt spread plus a floor (m/s^2), so a pothole's
    kick is cut while vibration and braking, which build up, pass.
    """

    def __init__(self, config: GatingConfig, floor: float = 1.5, mean_tau_s: float = 0.1, var_tau_s: float = 5.0,
                 warmup_s: float = 1.0, compiled: bool = True) -> None:
        self.config = config
        self._clip = clip_spike if compiled else clip_spike.py_func
        self.floor = floor
        self.mean_tau = mean_tau_s
        self.var_tau = var_tau_s
        self.warmup = warmup_s
        self.reset()

    def reset(self) -> None:
        self.mean: np.ndarray | None = None
        """the running mean and variance (per axis) the kernel updates in place"""
        self.var = np.zeros(3)
        self.elapsed = 0.0

    def apply(self, accel: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray | None]:
        """The sample, clipped; and what was cut off it per axis (None when nothing was)."""
        if self.mean is None:
            self.mean = accel.copy()
            return accel, None
        k = self.config.spike_sigma
        out, removed = np.empty(3), np.zeros(3)
        armed = k > 0 and self.elapsed >= self.warmup
        cut = self._clip(accel, self.mean, self.var, k, self.floor, armed, min(dt / self.mean_tau, 1.0),
                         min(dt / self.var_tau, 1.0), out, removed)
        self.elapsed += dt
        return (out, removed) if cut else (accel, None)
