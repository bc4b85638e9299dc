"""The two passes of the stop-by-stop smoother, combined (:mod:`imu_velocity.smoothing`).

A forward pass keeps its shared state (:meth:`~imu_velocity.strapdown.StrapdownEstimator.shared_state`:
vehicle-frame velocity, tilt, biases, mount, lever arm) at most every
:data:`~imu_velocity.stop_finder.SHARED_PERIOD_S` (:class:`SharedTrack`); the time-reversed pass from the stop
gives its own at the same samples (:class:`BackwardPass`); :func:`combine` weighs the two by their covariances. Also the growing row table
the smoother holds a segment in (:class:`Rows`). ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .error_state import SHARED_SIZE, SHARED_TIME_REVERSAL
from .estimate import Estimate
from .stop_finder import SHARED_PERIOD_S
from .strapdown import StrapdownEstimator

__all__ = ['FAULTED_DOUBT', 'BackwardPass', 'Rows', 'SharedTrack', 'combine', 'weighed', 'without_late_ends']

FUSE_BLOCK = 4096
"""shared states :func:`combine` combines at a time"""
FAULTED_DOUBT = 100.0
"""a faulty pass's shared covariance is taken this many times wider in the combination"""


def _grown(array: np.ndarray, used: int, size: int) -> np.ndarray:
    """``array`` with room for ``size`` rows, its first ``used`` kept: the new rows are left unwritten, so
    their memory is not touched until they are filled (a segment at 1 kHz is a few hundred megabytes)."""
    out = np.empty((size, *array.shape[1:]), dtype=array.dtype)
    out[:used] = array[:used]
    return out


class Rows:
    """An append-only float table kept in one growing array (a long drive is millions of rows)."""

    def __init__(self, width: int) -> None:
        self._data = np.empty((1024, width))
        self.n = 0

    def append(self, row: np.ndarray) -> None:
        self.extend(row[None])

    def extend(self, block: np.ndarray) -> None:
        if self.n + len(block) > len(self._data):
            self._data = _grown(self._data, self.n, max(2 * len(self._data), self.n + len(block)))
        self._data[self.n:self.n + len(block)] = block
        self.n += len(block)

    def view(self) -> np.ndarray:
        return self._data[:self.n]


@dataclass
class BackwardPass:
    shared: np.ndarray
    covariance: np.ndarray
    started_still: bool
    counters: dict[str, float]
    faulted: np.ndarray
    """per shared state: whether the pass was faulty there"""


class SharedTrack:
    """A forward pass's shared state (and its covariance, and whether the pass was faulty) at most every
    :data:`~imu_velocity.stop_finder.SHARED_PERIOD_S`, with the row each belongs to; kept in growing arrays."""

    def __init__(self, last: float = -math.inf) -> None:
        self._index = np.zeros(64, dtype=np.int64)
        self._state = np.zeros((64, SHARED_SIZE))
        self._covariance = np.zeros((64, SHARED_SIZE, SHARED_SIZE))
        self._faulted = np.zeros(64, dtype=bool)
        self.n = 0
        self.last = last
        self.started_still: bool | None = None
        """whether the pass had started still when it first kept a state"""

    def add(self, row: int, estimator: StrapdownEstimator, e: Estimate) -> None:
        """A pass's estimate, kept if it is a shared state's time (a pass run here, sample by sample)."""
        if e.calibrating or e.t - self.last < SHARED_PERIOD_S * 0.999:
            return
        self.last = e.t
        q, c = estimator.shared_state()
        self.extend(np.array([row]), q[None], c[None],
                    np.array([[e.fault is not None, estimator.started_still]], dtype=float))

    def extend(self, rows: np.ndarray, states: np.ndarray, covariances: np.ndarray, flags: np.ndarray) -> None:
        """Kept states (:func:`imu_velocity.stop_finder.share_into`'s flags: faulty, started still); a faulty
        pass's covariance is widened here (:func:`weighed`)."""
        k = len(rows)
        if not k:
            return
        if self.started_still is None:
            self.started_still = bool(flags[0, 1])
        if self.n + k > len(self._index):
            size = max(2 * len(self._index), self.n + k, 64)
            self._index, self._state, self._covariance, self._faulted = (
                _grown(x, self.n, size) for x in (self._index, self._state, self._covariance, self._faulted))
        faulted = flags[:, 0] == 1.0
        end = self.n + k
        self._index[self.n:end], self._state[self.n:end] = rows, states
        self._covariance[self.n:end], self._faulted[self.n:end] = weighed(covariances, faulted), faulted
        self.n = end

    def split(self, upto: int) -> tuple[SharedTrack, SharedTrack]:
        """The states of rows before ``upto``, and those after (their rows renumbered from ``upto``)."""
        before, after = SharedTrack(self.last), SharedTrack(self.last)
        before.started_still = self.started_still
        index, state, covariance, faulted = self.arrays()
        k = int(np.searchsorted(index, upto))  # the rows are in order: the parts are views, not copies
        for part, keep, shift in ((before, slice(0, k), 0), (after, slice(k, None), upto)):
            part._index, part._state, part._covariance, part._faulted = (index[keep] - shift, state[keep],
                                                                         covariance[keep], faulted[keep])
            part.n = part._index.size
        return before, after

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(row index, shared state, covariance, faulted) as arrays."""
        n = self.n
        return self._index[:n], self._state[:n], self._covariance[:n], self._faulted[:n]


def weighed(covariances: np.ndarray, faulted: np.ndarray, in_place: bool = False) -> np.ndarray:
    """The covariances the combination weighs shared states by. A pass its health monitor has found faulty
    counts for little: its covariance no longer describes its error, so it is widened by
    :data:`FAULTED_DOUBT` (tilt and biases as well as velocity, which the fault itself widens). A copy
    unless ``in_place``."""
    if not faulted.any():
        return covariances
    out = covariances if in_place else covariances.copy()
    out[faulted] *= FAULTED_DOUBT
    return out


def combine(q_f: np.ndarray, c_f: np.ndarray, backward: BackwardPass, forward_started_still: bool,
             faulted_f: np.ndarray) -> np.ndarray:
    """Vehicle-frame (forward, lateral) velocity at the shared-state instants: the two passes'
    shared states combined by their covariances (NaN where neither pass has one). The rows are combined
    :data:`FUSE_BLOCK` at a time: a segment's covariances, and each temporary of them, are tens of MB."""
    flip = SHARED_TIME_REVERSAL
    signs = np.outer(flip, flip)
    q_b = backward.shared * flip
    fused = np.full((q_f.shape[0], 2), np.nan)
    known_f, known_b = np.isfinite(q_f[:, 0]), np.isfinite(q_b[:, 0])
    both = known_f & known_b
    rows = np.flatnonzero(both)
    for start in range(0, rows.size, FUSE_BLOCK):
        block = rows[start:start + FUSE_BLOCK]
        fused[block] = _fuse(q_f[block], c_f[block], q_b[block], backward.covariance[block] * signs)[:, 0:2]
    # the velocities' own block of the covariance is the same in either time direction
    _velocities_alone(fused, both & (faulted_f | backward.faulted), q_f, c_f, q_b, backward.covariance)
    # where one pass is still calibrating it knows the vehicle stands (if its start was still);
    # otherwise the other pass is all there is
    only_f = known_f & ~known_b
    only_b = known_b & ~known_f
    fused[only_f] = 0.0 if backward.started_still else q_f[only_f, 0:2]
    fused[only_b] = 0.0 if forward_started_still else q_b[only_b, 0:2]
    return fused


def _velocities_alone(fused: np.ndarray, where: np.ndarray, q_f: np.ndarray, c_f: np.ndarray, q_b: np.ndarray,
                      c_b: np.ndarray) -> None:
    """Where a faulty pass's combination left the span of the two passes' velocities, combine the velocities
    alone, by their own covariances. A faulty pass's covariance no longer describes its error, and through
    the cross-covariances of the whole shared state (tilt, biases) the combination can land far from both
    (35 m/s where the passes said 3 and 0.7, at the join of two drives)."""
    v_f, v_b = q_f[where][:, 0:2], q_b[where][:, 0:2]
    outside = np.any((fused[where] < np.minimum(v_f, v_b) - 1e-9) | (fused[where] > np.maximum(v_f, v_b) + 1e-9),
                     axis=1)
    if not outside.any():
        return
    idx = np.flatnonzero(where)[outside]
    fused[idx] = _fuse(q_f[idx, 0:2], c_f[idx, 0:2, 0:2], q_b[idx, 0:2], c_b[idx, 0:2, 0:2])


def _fuse(q_f: np.ndarray, c_f: np.ndarray, q_b: np.ndarray, c_b: np.ndarray) -> np.ndarray:
    """Two estimates of the same rows combined by their covariances, row by row: q_f + c_f (c_f + c_b)^-1
    (q_b - q_f), the information-weighted mean, with one solve a row and no inverse. A component both hold
    exact (a lever arm given, ``nhc.lever_arm_sigma_m`` 0) has nothing to combine: it keeps the forward
    pass's value."""
    total = c_f + c_b
    rows, exact = np.nonzero(np.diagonal(total, axis1=1, axis2=2) <= 0.0)
    if rows.size:
        total = total.copy()
        total[rows, exact, exact] = 1.0
    gap = np.linalg.solve(total, (q_b - q_f)[:, :, None])
    return q_f + (c_f @ gap)[:, :, 0]


def without_late_ends(still: np.ndarray, t: np.ndarray, window_s: float) -> np.ndarray:
    """The still flags without the last window of each still stretch: the windowed detector says
    'moving' up to a window late (the filter undoes those updates; its flags do not show it)."""
    out = still.copy()
    ends = np.flatnonzero(still[:-1] & ~still[1:])
    for end in ends:
        start = end
        while start > 0 and still[start - 1] and t[end] - t[start - 1] <= window_s:
            start -= 1
        out[start:end + 1] = False
    return out
