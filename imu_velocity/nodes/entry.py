"""The nodes' console scripts: Ctrl-C or SIGTERM while the node's modules still load (rclpy and numpy
take seconds) ends the process quietly, as it does once the node spins (``common.spin_nodes``)."""

from __future__ import annotations

import importlib
import os
import signal
import sys

__all__ = ['comparison', 'driver', 'driver_lifecycle', 'estimator']


def _leave(code: int) -> None:
    """Exit at once: nothing is open yet, and a half-imported extension may have started threads that
    a normal exit would wait for."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _run(module: str, function: str = 'main') -> int:
    previous = signal.signal(signal.SIGTERM, lambda *_: _leave(128 + signal.SIGTERM))
    try:
        main = getattr(importlib.import_module(f'imu_velocity.nodes.{module}'), function)
    except KeyboardInterrupt:
        _leave(128 + signal.SIGINT)
    finally:
        signal.signal(signal.SIGTERM, previous)
    return main()


def driver() -> int:
    return _run('driver')


def driver_lifecycle() -> int:
    return _run('driver', 'lifecycle_main')


def estimator() -> int:
    return _run('estimator')


def comparison() -> int:
    return _run('comparison')
