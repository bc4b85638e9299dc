"""The sensor's own sample clock, recovered from the stamps its samples carry.

A sensor like the MPU-6050 samples on its own clock into a FIFO; the host stamps each sample when it
reads it: late by its loop's latency, in whole milliseconds, and after a stall (an SD card write, a
busy bus) a burst of samples stamped a millisecond apart that were taken a period apart. Integrating
over the stamps' steps puts milliseconds of error into every step, and on a car whose road shakes the
gyro by degrees a second that adds up to degrees of tilt over a drive.

:class:`SampleClock` follows the sensor's clock instead: each sample a period after the one before,
the period learnt from the stamps; never later than its own stamp (a sample is read after it is
taken, so a stamp earlier than the clock means the clock ran ahead); and moved on at once when the
stamps have all been late for ``clock.window_s`` (samples were lost on the way: the time they span is
added to the next step, so no integration time is lost). Stamps of a stream that keeps its period
pass within microseconds; those of a stream that does not follow one clock (the clock set right at
more than :data:`MAX_CORRECTED_FRACTION` of the samples: a sensor that samples irregularly, or a
host that stamps on arrival through a deep buffer) pass as they are. ROS-free.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .config import ClockConfig

__all__ = ['SampleClock', 'sample_times']

WARM_UP_SAMPLES = 16
"""the first samples pass as stamped; their steps give the first guess at the period"""
STEP_HISTORY = 1024
"""the period is learnt from this many of the latest stamp steps ..."""
PERIOD_EVERY = 64
"""... again after this many samples"""
STAMP_RESOLUTION_S = 0.001
"""a stamp may read up to this early (a logger's millisecond clock rounds down); the clock is pulled back
only to a stamp earlier than it by twice this, and moved on to this short of the earliest late stamp"""
CHECK_AFTER_STEPS = 256
"""the clock is judged once its period has been learnt from this many steps ..."""
CHECK_SAMPLES = 512
MAX_CORRECTED_FRACTION = 0.02
"""where the clock had to be pulled back or moved on at more than this part of the last
:data:`CHECK_SAMPLES` samples, the stamps do not follow one clock: they pass as they are"""


def typical_step(steps: np.ndarray) -> float:
    """The sample period stamp steps show: the mean of the steps within half and one and a half times their
    median (a gap, a stall and the burst after it left out; millisecond stamps of a 120 Hz sensor step 8 and
    9 ms, and their mean is the period)."""
    median = float(np.median(steps))
    usual = steps[(steps > 0.5 * median) & (steps < 1.5 * median)]
    return float(usual.mean()) if usual.size else median


class SampleClock:
    """Feed each sample's stamp (s, strictly increasing) with :meth:`add`; it returns the sample's time."""

    def __init__(self, config: ClockConfig, max_step_s: float = math.inf) -> None:
        self.config = config
        self.max_step_s = max_step_s
        """a stamp step longer than this is a gap in the data, not a stall: the clock starts again there"""
        self.reset()

    def reset(self) -> None:
        self.period: float | None = None
        """the sensor's sample period as learnt, s"""
        self.t: float | None = None
        self.stamp: float | None = None
        """the last stamp that moved on"""
        self._steps = np.empty(STEP_HISTORY)
        self._n_steps = 0
        self._lateness: deque[tuple[float, float]] = deque()
        """(stamp, stamp - time) of the recent samples, the smallest lateness first"""
        self._since = 0.0
        """the stamp from which the stamps' lateness is watched (the warm-up's end, or the last move on)"""
        self.pulled_back = 0
        """samples whose stamp came before the clock (it ran ahead)"""
        self.moved_on = 0
        """times the stamps showed the clock behind (samples lost on the way)"""
        self._corrected: deque[bool] = deque(maxlen=CHECK_SAMPLES)
        self._n_corrected = 0
        self.follows_a_clock = True
        """whether the recent stamps follow one clock (else they pass as stamped)"""

    def add(self, stamp: float) -> float:
        """The time of the sample stamped ``stamp``. A stamp that does not move on (repeated, out of order,
        not finite) gets the last sample's time, or itself: the filter rejects it as it would the stamp."""
        if not self.config.enabled or not math.isfinite(stamp):
            return stamp
        if self.stamp is not None and stamp <= self.stamp:
            return min(stamp, self.t)
        if self.stamp is not None and stamp - self.stamp > self.max_step_s:
            self.reset()
        if self.stamp is not None:
            self._steps[self._n_steps % STEP_HISTORY] = stamp - self.stamp
            self._n_steps += 1
        self.stamp = stamp
        if self._n_steps < WARM_UP_SAMPLES:
            self.t = stamp
            return stamp
        if self.period is None or self._n_steps % PERIOD_EVERY == 0:
            self.period = typical_step(self._steps[:min(self._n_steps, STEP_HISTORY)])
            if self._n_steps == WARM_UP_SAMPLES:
                self._since = stamp
        period = self.period
        t = self.t + period
        tolerance = min(STAMP_RESOLUTION_S, 0.25 * period)
        pulled_back = stamp + 2.0 * tolerance < t
        if pulled_back:
            t = max(stamp + tolerance, self.t + 0.25 * period)
            self.pulled_back += 1
        self.t = self._move_on_if_behind(stamp, t, period, tolerance)
        followed = self.follows_a_clock
        if self._n_steps > CHECK_AFTER_STEPS:
            self._check(pulled_back or self.t != t)
        if not self.follows_a_clock:
            return stamp
        if not followed:  # the stamps follow a clock again: it starts from this one
            self.t = stamp
        return self.t

    def _check(self, corrected: bool) -> None:
        """Keep count of how often the clock had to be set right lately."""
        window = self._corrected
        if len(window) == window.maxlen:
            self._n_corrected -= window[0]
        window.append(corrected)
        self._n_corrected += corrected
        self.follows_a_clock = self._n_corrected <= MAX_CORRECTED_FRACTION * CHECK_SAMPLES

    def _move_on_if_behind(self, stamp: float, t: float, period: float, tolerance: float) -> float:
        """The time of this sample, moved on if every stamp of the last window came this late or later."""
        lateness = stamp - t
        window = self._lateness
        while window and window[-1][1] >= lateness:
            window.pop()
        window.append((stamp, lateness))
        while stamp - window[0][0] > self.config.window_s:
            window.popleft()
        least = window[0][1]
        if stamp - self._since >= self.config.window_s and least > tolerance + 0.25 * period:
            t += least - tolerance
            self.moved_on += 1
            window.clear()
            self._since = stamp
        return t


def sample_times(stamps: np.ndarray, config: ClockConfig, max_step_s: float = math.inf) -> np.ndarray:
    """Every stamp of a recording through one :class:`SampleClock`, as the node takes them one by one."""
    clock = SampleClock(config, max_step_s)
    return np.array([clock.add(float(s)) for s in stamps], dtype=float)
