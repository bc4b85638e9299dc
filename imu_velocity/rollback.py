"""Undoing the zero-velocity updates a windowed still detector makes after the vehicle has moved off.

The detector looks back a whole window, so it leaves 'still' late: the vehicle was already moving
during the last window's zero-velocity updates. :class:`LateZuptRollback` keeps that window of samples,
each with the filter's state before it, so the filter can go back to the state before the window and
run its samples again without those updates. ROS-free.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .strapdown import StrapdownEstimator

__all__ = ['LateZuptRollback']


class LateZuptRollback:
    """The last :attr:`StrapdownEstimator.late_window_s` of samples, each with the state before it."""

    def __init__(self) -> None:
        self._history: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray, tuple]] = deque()
        self.replaying = False
        """True while the window's samples run again (the detector then has no say)"""

    def clear(self) -> None:
        """Forget the window: the samples before now belong to a state no rollback may return to."""
        self._history.clear()

    def remember(self, est: StrapdownEstimator, t: float, accel: np.ndarray, gyro: np.ndarray,
                 doubt: np.ndarray) -> None:
        """One sample about to be processed, with the filter's state before it."""
        self._history.append((t, accel, gyro, doubt, est._snapshot()))
        keep = est.late_window_s
        while self._history and t - self._history[0][0] > keep:
            self._history.popleft()

    def undo(self, est: StrapdownEstimator) -> bool:
        """Go back to the state before the window and run its samples again (``est._step``) without
        zero-velocity updates; returns whether there was a window to undo."""
        if len(self._history) < 2:
            return False
        history = list(self._history)
        est._restore(history[0][4])
        self.replaying = True
        try:
            prev_t = history[0][0] - (history[1][0] - history[0][0])
            for t, accel, gyro, doubt, _ in history:
                est._step(t, accel, gyro, t - prev_t if prev_t < t else 1e-3, doubt)
                prev_t = t
        finally:
            self.replaying = False
        return True
