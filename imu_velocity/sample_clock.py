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
host that stamps on arrival through a deep buffer) pass as they are. Compiled (numba): :func:`clock_add` is one sample, :meth:`SampleClock.run` a recording. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .config import ClockConfig

__all__ = ['SampleClock', 'clock_add', 'sample_times', 'typical_step']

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


(_PERIOD, _T, _STAMP, _N_STEPS, _SINCE, _PULLED_BACK, _MOVED_ON, _N_CORRECTED, _FOLLOWS, _LATE_HEAD, _LATE_COUNT,
 _CHECK_HEAD, _CHECK_COUNT, _SIZE) = range(14)
"""the clock's state (NaN in ``_PERIOD``, ``_T``, ``_STAMP``: none yet); the rings beside it: the stamp steps,
the recent (stamp, lateness) with the smallest lateness first, whether the clock was set right lately"""


@njit(cache=True)
def typical_step(steps: np.ndarray) -> float:
    """The sample period stamp steps show: the mean of the steps within half and one and a half times their
    median (a gap, a stall and the burst after it left out; millisecond stamps of a 120 Hz sensor step 8 and
    9 ms, and their mean is the period)."""
    median = np.median(steps)
    total, n = 0.0, 0
    for step in steps:
        if 0.5 * median < step < 1.5 * median:
            total += step
            n += 1
    return total / n if n else median


@njit(cache=True)
def _reset(c: np.ndarray) -> None:
    c[:] = 0.0
    c[_PERIOD] = c[_T] = c[_STAMP] = np.nan
    c[_FOLLOWS] = 1.0


@njit(cache=True)
def _move_on_if_behind(c: np.ndarray, late_stamp: np.ndarray, late_value: np.ndarray, window_s: float,
                       stamp: float, t: float, period: float, tolerance: float) -> float:
    """The time of this sample, moved on if every stamp of the last window came this late or later."""
    capacity = late_stamp.size
    lateness = stamp - t
    head = int(c[_LATE_HEAD])
    count = int(c[_LATE_COUNT])
    while count and late_value[(head + count - 1) % capacity] >= lateness:
        count -= 1
    slot = (head + count) % capacity
    late_stamp[slot], late_value[slot] = stamp, lateness
    count += 1
    while stamp - late_stamp[head] > window_s:
        head = (head + 1) % capacity
        count -= 1
    least = late_value[head]
    if stamp - c[_SINCE] >= window_s and least > tolerance + 0.25 * period:
        t += least - tolerance
        c[_MOVED_ON] += 1
        count = 0
        c[_SINCE] = stamp
    c[_LATE_HEAD], c[_LATE_COUNT] = head, count
    return t


@njit(cache=True)
def _check(c: np.ndarray, corrected: np.ndarray, was_corrected: bool) -> None:
    """Keep count of how often the clock had to be set right lately (the last :data:`CHECK_SAMPLES`)."""
    head, count = int(c[_CHECK_HEAD]), int(c[_CHECK_COUNT])
    if count == CHECK_SAMPLES:
        c[_N_CORRECTED] -= corrected[head]
        head = (head + 1) % CHECK_SAMPLES
        count -= 1
    corrected[(head + count) % CHECK_SAMPLES] = was_corrected
    c[_N_CORRECTED] += was_corrected
    c[_CHECK_HEAD], c[_CHECK_COUNT] = head, count + 1
    c[_FOLLOWS] = 1.0 if c[_N_CORRECTED] <= MAX_CORRECTED_FRACTION * CHECK_SAMPLES else 0.0


@njit(cache=True)
def clock_add(c: np.ndarray, steps: np.ndarray, late_stamp: np.ndarray, late_value: np.ndarray,
              corrected: np.ndarray, enabled: bool, window_s: float, max_step_s: float, stamp: float) -> float:
    """:meth:`SampleClock.add` on the clock's arrays (the lateness ring must have room for one more)."""
    if not enabled or not math.isfinite(stamp):
        return stamp
    if not math.isnan(c[_STAMP]) and stamp <= c[_STAMP]:
        return min(stamp, c[_T])
    if not math.isnan(c[_STAMP]) and stamp - c[_STAMP] > max_step_s:
        _reset(c)
    if not math.isnan(c[_STAMP]):
        steps[int(c[_N_STEPS]) % STEP_HISTORY] = stamp - c[_STAMP]
        c[_N_STEPS] += 1
    c[_STAMP] = stamp
    n_steps = int(c[_N_STEPS])
    if n_steps < WARM_UP_SAMPLES:
        c[_T] = stamp
        return stamp
    if math.isnan(c[_PERIOD]) or n_steps % PERIOD_EVERY == 0:
        c[_PERIOD] = typical_step(steps[:min(n_steps, STEP_HISTORY)])
        if n_steps == WARM_UP_SAMPLES:
            c[_SINCE] = stamp
    period = c[_PERIOD]
    t = c[_T] + period
    tolerance = min(STAMP_RESOLUTION_S, 0.25 * period)
    pulled_back = stamp + 2.0 * tolerance < t
    if pulled_back:
        t = max(stamp + tolerance, c[_T] + 0.25 * period)
        c[_PULLED_BACK] += 1
    c[_T] = _move_on_if_behind(c, late_stamp, late_value, window_s, stamp, t, period, tolerance)
    followed = c[_FOLLOWS] != 0.0
    if n_steps > CHECK_AFTER_STEPS:
        _check(c, corrected, pulled_back or c[_T] != t)
    if not c[_FOLLOWS]:
        return stamp
    if not followed:  # the stamps follow a clock again: it starts from this one
        c[_T] = stamp
    return c[_T]


@njit(cache=True)
def clock_run(c: np.ndarray, steps: np.ndarray, late_stamp: np.ndarray, late_value: np.ndarray,
              corrected: np.ndarray, enabled: bool, window_s: float, max_step_s: float, stamps: np.ndarray,
              start: int, out: np.ndarray) -> int:
    """:func:`clock_add` of every stamp from ``start`` into ``out``, until the end or the lateness ring is full
    (returns where it stopped)."""
    for i in range(start, stamps.size):
        if c[_LATE_COUNT] >= late_stamp.size:
            return i
        out[i] = clock_add(c, steps, late_stamp, late_value, corrected, enabled, window_s, max_step_s, stamps[i])
    return stamps.size


class SampleClock:
    """Feed each sample's stamp (s, strictly increasing) with :meth:`add`; it returns the sample's time. Its
    state is a few arrays the compiled :func:`clock_add` changes."""

    def __init__(self, config: ClockConfig, max_step_s: float = math.inf) -> None:
        self.config = config
        self.max_step_s = max_step_s
        """a stamp step longer than this is a gap in the data, not a stall: the clock starts again there"""
        self._state = np.zeros(_SIZE)
        self._steps = np.empty(STEP_HISTORY)
        self._late_stamp, self._late_value = np.empty(256), np.empty(256)
        self._corrected = np.zeros(CHECK_SAMPLES)
        self.reset()

    def reset(self) -> None:
        _reset(self._state)

    def _value(self, index: int) -> float | None:
        value = float(self._state[index])
        return None if math.isnan(value) else value

    @property
    def period(self) -> float | None:
        """the sensor's sample period as learnt, s"""
        return self._value(_PERIOD)

    @property
    def t(self) -> float | None:
        return self._value(_T)

    @property
    def stamp(self) -> float | None:
        """the last stamp that moved on"""
        return self._value(_STAMP)

    @property
    def pulled_back(self) -> int:
        """samples whose stamp came before the clock (it ran ahead)"""
        return int(self._state[_PULLED_BACK])

    @property
    def moved_on(self) -> int:
        """times the stamps showed the clock behind (samples lost on the way)"""
        return int(self._state[_MOVED_ON])

    @property
    def follows_a_clock(self) -> bool:
        """whether the recent stamps follow one clock (else they pass as stamped)"""
        return bool(self._state[_FOLLOWS])

    def _make_room(self) -> None:
        """Twice the lateness ring, its entries in order from slot 0."""
        head, count, size = int(self._state[_LATE_HEAD]), int(self._state[_LATE_COUNT]), self._late_stamp.size
        order = (head + np.arange(count)) % size
        for name in ('_late_stamp', '_late_value'):
            grown = np.empty(2 * size)
            grown[:count] = getattr(self, name)[order]
            setattr(self, name, grown)
        self._state[_LATE_HEAD] = 0

    def _arrays(self) -> tuple:
        c = self.config
        return (self._state, self._steps, self._late_stamp, self._late_value, self._corrected, bool(c.enabled),
                float(c.window_s), float(self.max_step_s))

    def add(self, stamp: float) -> float:
        """The time of the sample stamped ``stamp``. A stamp that does not move on (repeated, out of order,
        not finite) gets the last sample's time, or itself: the filter rejects it as it would the stamp."""
        if self._state[_LATE_COUNT] >= self._late_stamp.size:
            self._make_room()
        return float(clock_add(*self._arrays(), float(stamp)))

    def run(self, stamps: np.ndarray) -> np.ndarray:
        """:meth:`add` of every stamp of a recording, compiled."""
        stamps = np.ascontiguousarray(stamps, dtype=float)
        out = np.empty(stamps.size)
        i = 0
        while i < stamps.size:
            i = clock_run(*self._arrays(), stamps, i, out)
            if i < stamps.size:
                self._make_room()
        return out


def sample_times(stamps: np.ndarray, config: ClockConfig, max_step_s: float = math.inf) -> np.ndarray:
    """Every stamp of a recording through one :class:`SampleClock`, as the node takes them one by one."""
    return SampleClock(config, max_step_s).run(stamps)
