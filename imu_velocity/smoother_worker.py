"""The stop-by-stop smoother live, in a process of its own (the estimator node's ``smoothed/path``).

:class:`SmootherWorker` runs a :class:`~imu_velocity.smoothing.StopSmoother` in a spawned, niced
process, so the node's IMU callback only queues samples; the segments come back as they close. ROS-free.
"""

from __future__ import annotations

import copy
import multiprocessing
import os
import queue
import signal
import time

import numpy as np

from .config import EstimatorConfig
from .smoothing import SmoothedSegment, StopSmoother

__all__ = ['SmootherWorker']

_BATCH = 250
_NICENESS = 10
_READY = 'ready'


def _serve(config: EstimatorConfig, inbox, outbox) -> None:
    # background work: the process that feeds it (the estimator's 1 kHz callback) goes first
    os.nice(_NICENESS)
    # Ctrl-C reaches the whole process group: the parent decides when this process stops (it asks
    # for the last segment first)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = multiprocessing.parent_process()
    from .warm_up import warm_up

    warm_up()  # the compiled code loaded (from numba's cache) before the first batch comes
    smoother = StopSmoother(config, outbox.put)
    outbox.put(_READY)
    while True:
        try:
            item = inbox.get(timeout=1.0)
        except queue.Empty:
            if parent is not None and not parent.is_alive():
                return
            continue
        if isinstance(item, tuple):
            config = item[1]
            smoother.reconfigure(config)
            continue
        if isinstance(item, str):
            if item == 'reset':
                smoother = StopSmoother(config, outbox.put)
                continue
            smoother.finish()
            outbox.put('finished')
            return
        # a batch through the compiled loop, as sample by sample (StopSmoother.add) would take it
        smoother.add_many(item[:, 0], item[:, 1:4], item[:, 4:7])


class SmootherWorker:
    """A :class:`StopSmoother` in a process of its own, so the caller (the estimator node's IMU
    callback) never waits on a backward pass; samples go over in batches."""

    def __init__(self, config: EstimatorConfig) -> None:
        context = multiprocessing.get_context('spawn')
        self._inbox = context.Queue()
        self._outbox = context.Queue()
        self._batch: list[np.ndarray] = []
        self._closed = False
        self._process = context.Process(target=_serve, args=(copy.deepcopy(config), self._inbox, self._outbox),
                                        name='imu_velocity smoother', daemon=True)
        self._process.start()

    def wait_ready(self, timeout_s: float = 300.0) -> bool:
        """Wait until the process has loaded the compiled smoother (a few seconds; minutes if it must compile
        it first), so that its start-up does not compete with the first samples; False if it did not in time
        (it goes on starting, and the samples wait in its queue meanwhile)."""
        deadline = time.monotonic() + timeout_s
        while self.alive and time.monotonic() < deadline:
            try:
                if self._outbox.get(timeout=0.2) == _READY:
                    return True
            except queue.Empty:
                continue
        return False

    @property
    def alive(self) -> bool:
        """Whether the process runs (it may have died: out of memory, killed)."""
        return self._process.is_alive()

    def add(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
        self._batch.append(np.concatenate([[t], accel, gyro]))
        if len(self._batch) >= _BATCH:
            self.flush()

    def flush(self) -> None:
        if self._closed:
            self._batch = []
        elif self._batch:
            self._inbox.put(np.array(self._batch))
            self._batch = []

    def reset(self) -> None:
        self._batch = []
        self._inbox.put('reset')

    def configure(self, config: EstimatorConfig) -> None:
        self.flush()
        self._inbox.put(('config', copy.deepcopy(config)))

    def results(self) -> list[SmoothedSegment]:
        """The segments smoothed since the last call (never waits)."""
        out = []
        while True:
            try:
                item = self._outbox.get_nowait()
            except queue.Empty:
                return out
            if isinstance(item, SmoothedSegment):
                out.append(item)

    def finish(self, timeout_s: float = 60.0) -> list[SmoothedSegment]:
        """Smooth what is left and stop the process; the segments not yet collected."""
        if not self.alive:
            self.close()
            return []
        self.flush()
        self._inbox.put('finish')
        out = []
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                item = self._outbox.get(timeout=0.2)
            except queue.Empty:
                if not self.alive:  # killed with the process group (SIGTERM): no last segment
                    break
                continue
            if isinstance(item, SmoothedSegment):
                out.append(item)
            elif item == 'finished':
                break
        self.close()
        return out

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._process.is_alive():
            self._process.terminate()
        self._process.join(timeout=5.0)
        # whatever is still queued for a process that is gone must not hold up the caller's exit
        self._inbox.cancel_join_thread()
        self._inbox.close()
