"""What a node can tell about its input stream: arrival rate beside stamp rate, staleness, lost messages.

Stamps say how the data was sampled, arrival (wall) times how it reaches the node: a replay at 4×
speed has 120 Hz stamps arriving at 480 Hz, a stalled driver has neither. A message lost on the way
(a full DDS queue) leaves a hole in the stamps a whole number of sample periods long, which is how
lost messages are counted here. ROS-free.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

__all__ = ['InputMonitor', 'RateStats']

LOSS_FACTOR = 1.5
"""a stamp step this many sample periods long or more means messages went missing"""


class RateStats:
    """Achieved rate and jitter of a series of times over the last ``window`` of them."""

    def __init__(self, window: int = 500) -> None:
        self.times: deque[float] = deque(maxlen=window)

    def add(self, t: float) -> None:
        self.times.append(t)

    @property
    def rate_hz(self) -> float:
        if len(self.times) < 2 or self.times[-1] <= self.times[0]:
            return 0.0
        return (len(self.times) - 1) / (self.times[-1] - self.times[0])

    @property
    def jitter_s(self) -> float:
        """Std of the steps between times."""
        if len(self.times) < 3:
            return 0.0
        return float(np.std(np.diff(np.asarray(self.times))))

    @property
    def period_s(self) -> float:
        """Median step between times (0 until there are two)."""
        if len(self.times) < 2:
            return 0.0
        return float(np.median(np.diff(np.asarray(self.times))))


class InputMonitor:
    """Feed every message with :meth:`add` (its stamp, and the wall time it arrived at)."""

    def __init__(self, window: int = 500) -> None:
        self.stamps = RateStats(window)
        self.arrivals = RateStats(window)
        self.received = 0
        self._missing = 0
        self._caught_up = 0
        self._lag: deque[float] = deque(maxlen=window)
        self._period = 0.0
        self._unstamped = 0

    def add(self, stamp: float, arrival: float) -> None:
        """One message; a stamp that is not finite counts as received and arrived, not as a stamp (it
        would make every stamp figure NaN for a whole window)."""
        self.received += 1
        if not math.isfinite(stamp):
            self.arrivals.add(arrival)
            self._unstamped += 1  # it arrived: the hole it leaves in the stamps is no lost message
            return
        if self.stamps.times and self._period > 0:
            step = stamp - self.stamps.times[-1]
            if step >= LOSS_FACTOR * self._period:
                self._missing += max(int(round(step / self._period)) - 1 - self._unstamped, 0)
            elif step < self._period / LOSS_FACTOR and self._caught_up < self._missing:
                self._caught_up += 1
        self._unstamped = 0
        self.stamps.add(stamp)
        self.arrivals.add(arrival)
        self._lag.append(arrival - stamp)
        if self.received % 50 == 2:  # the period is a median: refresh it now and then, not per message
            self._period = self.stamps.period_s

    @property
    def lost(self) -> int:
        """Messages missing from the stamps (holes of whole sample periods) and not made up by a burst
        after them (a logger that stalls reads what waited at once), over the node's life."""
        return self._missing - self._caught_up

    def age_s(self, now: float) -> float | None:
        """Wall time since the last message arrived (None before the first)."""
        return None if not self.arrivals.times else now - self.arrivals.times[-1]

    @property
    def lag_s(self) -> float:
        """Median of arrival time minus stamp: the input's latency when both are on one clock."""
        return float(np.median(self._lag)) if self._lag else 0.0

    def values(self, now: float, prefix: str = 'input') -> dict[str, str]:
        """The figures for a diagnostics status, named ``prefix_*`` (the stamp figures ``stamp_*``)."""
        age = self.age_s(now)
        return {
            f'{prefix}_count': str(self.received),
            f'{prefix}_lost': str(self.lost),
            f'{prefix}_rate_hz': f'{self.arrivals.rate_hz:.2f}',
            f'{prefix}_jitter_ms': f'{1e3 * self.arrivals.jitter_s:.3f}',
            'stamp_rate_hz': f'{self.stamps.rate_hz:.2f}',
            'stamp_jitter_ms': f'{1e3 * self.stamps.jitter_s:.3f}',
            f'{prefix}_lag_ms': f'{1e3 * self.lag_s:.3f}',
            f'last_{prefix}_age_s': '' if age is None else f'{age:.3f}',
        }
