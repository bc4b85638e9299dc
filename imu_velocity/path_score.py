"""A method's path scored against ground truth as it is made, a piece at a time.

``compare`` on an hour at 1 kHz is millions of samples per method; holding every method's path whole only
to score it was most of its memory. :class:`PathSink` takes a path in pieces (consecutive samples: a
stretch of the forward filter, a smoothed segment), scores it at full rate as they come — distance,
end point, final and highest speed, the path at the truth's stamps for its RMSE — and keeps the path
whole or thinned. :func:`score_path` is the same score of a whole path. ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .rotation import rotate_planar
from .types import GroundTruth, PlanarPath

__all__ = ['MOVING_MPS', 'THIN_PERIOD_S', 'MethodScore', 'PathSink', 'align_to_truth', 'finite_or_none', 'score_path']

THIN_PERIOD_S = 0.1
"""a thinned path keeps the first sample of each such period (and the last)"""
MOVING_MPS = 1.0
"""a truth this fast is moving: issue 9's bar declares no stop there"""


@dataclass
class MethodScore:
    distance_m: float
    end_xy: list[float]
    final_speed_mps: float
    distance_error_pct: float | None
    end_error_m: float | None
    path_rmse_m: float | None
    max_speed_mps: float | None = None
    stood_while_moving_s: float | None = None
    """how long the method said standing while the truth moved at :data:`MOVING_MPS` or more (None: the method
    says no standing, or the truth has no speed)"""

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def finite_or_none(value: float | None) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return float(value)


class _Direction:
    """A path's direction from its start once it has travelled ``distance`` metres along its samples (the
    first sample at or past it), from positions about the start given a piece at a time; None until then,
    and for a distance that is not positive."""

    def __init__(self, distance: float) -> None:
        self.distance = distance
        self.heading: float | None = None
        self._travelled = 0.0

    def add(self, xy: np.ndarray) -> None:
        """The next positions, the last one before them first (if any)."""
        if self.heading is not None or self.distance <= 0:
            return
        travelled = self._travelled + np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        k = int(np.searchsorted(travelled, self.distance))
        if k < len(xy):
            self.heading = math.atan2(xy[k, 1], xy[k, 0])
        self._travelled = float(travelled[-1])


def _heading_after(xy: np.ndarray, distance: float) -> float | None:
    """:class:`_Direction` of a whole path."""
    direction = _Direction(distance)
    direction.add(xy - xy[0])
    return direction.heading


def _turn_to_truth(truth: GroundTruth, distance: float, h_path: float | None) -> float | None:
    """The rotation that puts a path whose direction after ``distance`` metres is ``h_path`` in the truth's
    frame; None when either has no such direction."""
    h_truth = _heading_after(truth.xy - truth.xy[0], distance)
    return None if h_truth is None or h_path is None else h_truth - h_path


def align_to_truth(xy: np.ndarray, truth: GroundTruth, distance: float) -> np.ndarray:
    """Rotate a path about its start so its direction after ``distance`` metres matches the truth's.

    IMU-only odometry has no absolute heading: its odom frame starts at yaw 0.
    The truth is in ENU. One rigid rotation, fixed by the first metres of
    travel, puts both in one frame; nothing later is fitted.
    """
    if not truth.has_path:
        return xy
    turn = _turn_to_truth(truth, distance, _heading_after(xy - xy[0], distance))
    return xy - xy[0] if turn is None else rotate_planar(turn, xy - xy[0])


class _Scorer:
    """The running score of a path given in pieces."""

    def __init__(self, truth: GroundTruth | None, align_distance: float) -> None:
        self.truth = truth
        self.align_distance = align_distance
        self.start: np.ndarray | None = None
        self.last: tuple[float, np.ndarray, float] | None = None
        """(t, xy, speed) of the last sample so far"""
        self.distance = 0.0
        self.max_speed = 0.0
        self.direction = _Direction(align_distance)
        self.at_truth = np.full((truth.t.size, 2), np.nan) if truth is not None and truth.has_path else None
        """the path (about its start, not yet turned) at the truth's stamps it spans"""
        self.stood_while_moving: float | None = None

    def add(self, t: np.ndarray, xy: np.ndarray, speed: np.ndarray, still: np.ndarray | None = None) -> None:
        if not t.size:
            return
        if still is not None and self.truth is not None and self.truth.speed is not None and self.truth.speed.size:
            self._stood(t, still)
        if self.start is None:
            self.start = xy[0].copy()
        else:
            t = np.concatenate([[self.last[0]], t])
            xy = np.concatenate([self.last[1][None, :], xy])
            speed = np.concatenate([[self.last[2]], speed])
        self.distance += float(np.trapezoid(speed, t)) if t.size > 1 else 0.0
        self.max_speed = max(self.max_speed, float(np.max(speed)))
        self.direction.add(xy - self.start)
        if self.at_truth is not None:
            inside = np.flatnonzero((self.truth.t >= t[0]) & (self.truth.t <= t[-1]))
            for j in range(2):
                self.at_truth[inside, j] = np.interp(self.truth.t[inside], t, xy[:, j] - self.start[j])
        self.last = (float(t[-1]), xy[-1].copy(), float(speed[-1]))

    def _stood(self, t: np.ndarray, still: np.ndarray) -> None:
        """Each standing sample's step (from the sample before it) where the truth moved."""
        before = t[0] if self.last is None else self.last[0]
        steps = np.diff(t, prepend=before)
        moving = np.interp(t, self.truth.t, self.truth.speed) >= MOVING_MPS
        self.stood_while_moving = (self.stood_while_moving or 0.0) + float(steps[still & moving].sum())

    def turn(self) -> float | None:
        if self.at_truth is None:
            return None
        return _turn_to_truth(self.truth, self.align_distance, self.direction.heading)

    def score(self) -> MethodScore:
        if self.last is None:
            raise ValueError('a path with no samples has no score')
        end = self.last[1] - self.start
        truth = self.truth
        if truth is None:
            return MethodScore(self.distance, [float(end[0]), float(end[1])], self.last[2], None, None, None,
                               self.max_speed)
        truth_distance = truth.distance
        err_pct = 100.0 * (self.distance - truth_distance) / truth_distance if truth_distance > 0 else None
        end_error = rmse = None
        if self.at_truth is not None:
            turn = self.turn()
            turned = (lambda xy: xy) if turn is None else (lambda xy: rotate_planar(turn, xy))
            end = turned(end[None, :])[0]
            truth_xy = truth.xy - truth.xy[0]
            end_error = float(np.hypot(*(end - truth_xy[-1])))
            inside = np.isfinite(self.at_truth[:, 0])
            if inside.any():
                e = turned(self.at_truth[inside]) - truth_xy[inside]
                rmse = float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))
        return MethodScore(float(self.distance), [float(end[0]), float(end[1])], self.last[2], finite_or_none(err_pct),
                           finite_or_none(end_error), finite_or_none(rmse), self.max_speed, self.stood_while_moving)


class PathSink:
    """One method's path as it is made, a piece (consecutive samples, a :class:`PlanarPath`) at a time:
    scored at full rate as the pieces come, and kept whole or (``keep=False``) thinned to the first sample of
    each :data:`THIN_PERIOD_S` and the last, its per-sample extras left out. The kept path's ``extras``
    get ``xy_aligned``: its positions about the start, turned into the truth's frame."""

    def __init__(self, method: str, truth: GroundTruth | None = None, align_distance: float = 0.0,
                 keep: bool = True) -> None:
        self.method = method
        self.keep = keep
        self._scorer = _Scorer(truth, align_distance)
        self._pieces: list[PlanarPath] = []
        self._slot = -math.inf
        self._t0: float | None = None
        self._last: PlanarPath | None = None

    @property
    def empty(self) -> bool:
        """whether no piece has had a sample yet"""
        return self._scorer.last is None

    def add(self, piece: PlanarPath) -> None:
        if not piece.t.size:
            return
        self._scorer.add(piece.t, piece.xy, piece.speed, piece.extras.get('still'))
        if self.keep:
            self._pieces.append(piece)
            return
        self._t0 = float(piece.t[0]) if self._t0 is None else self._t0
        slot = np.floor((piece.t - self._t0) / THIN_PERIOD_S)
        first = np.flatnonzero(slot > np.concatenate([[self._slot], slot[:-1]]))
        self._slot = float(slot[-1])
        if first.size:
            self._pieces.append(_rows(piece, first))
        self._last = _rows(piece, np.array([piece.t.size - 1]))

    def finish(self) -> tuple[PlanarPath, MethodScore]:
        """The path (whole, or thinned) and its score; ValueError when no piece had a sample."""
        score = self._scorer.score()
        pieces = self._pieces
        if not self.keep and self._last is not None and pieces[-1].t[-1] != self._last.t[-1]:
            pieces = [*pieces, self._last]
        path = pieces[0] if len(pieces) == 1 else _joined(self.method, pieces)
        path.method = self.method
        start = path.xy[0]
        turn = self._scorer.turn()
        path.extras['xy_aligned'] = path.xy - start if turn is None else rotate_planar(turn, path.xy - start)
        return path, score


def _rows(path: PlanarPath, rows: np.ndarray) -> PlanarPath:
    return PlanarPath(path.method, path.t[rows], path.xy[rows], path.velocity[rows], path.heading[rows])


def _joined(method: str, pieces: list[PlanarPath]) -> PlanarPath:
    """Consecutive pieces as one path (their accel and the extras every piece has, too)."""
    accel = None if any(p.accel_filtered is None for p in pieces) else np.concatenate(
        [p.accel_filtered for p in pieces])
    keys = set.intersection(*(set(p.extras) for p in pieces))
    return PlanarPath(method, *(np.concatenate([getattr(p, name) for p in pieces])
                                for name in ('t', 'xy', 'velocity', 'heading')), accel_filtered=accel,
                      extras={k: np.concatenate([p.extras[k] for p in pieces]) for k in sorted(keys)})


def score_path(path: PlanarPath, truth: GroundTruth | None, align_distance: float) -> tuple[MethodScore, np.ndarray]:
    """A whole path's score, and its positions about the start turned into the truth's frame."""
    sink = PathSink(path.method, truth, align_distance)
    sink.add(PlanarPath(path.method, path.t, path.xy, path.velocity, path.heading))
    kept, score = sink.finish()
    return score, kept.extras['xy_aligned']
