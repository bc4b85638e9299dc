"""The nodes' console scripts: Ctrl-C or SIGTERM while the node's modules still load (rclpy and numpy
take seconds) ends the process quietly, as it does once the node spins (``common.spin_nodes``).

A supervisor (or a test) that sets ``IMU_VELOCITY_SIGNALS_READY`` to a file name gets that file
written once the process takes signals this way."""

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
    # not KeyboardInterrupt: an extension being imported may swallow it, and the node would start anyway.
    # The handlers stay until spin_nodes puts its own (no moment with Python's defaults in between).
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: _leave(128 + signum))
    ready = os.environ.get('IMU_VELOCITY_SIGNALS_READY')
    if ready:
        with open(ready, 'w') as f:
            f.write(str(os.getpid()))
    main = getattr(importlib.import_module(f'imu_velocity.nodes.{module}'), function)
    return main()


def driver() -> int:
    return _run('driver')


def driver_lifecycle() -> int:
    return _run('driver', 'lifecycle_main')


def estimator() -> int:
    return _run('estimator')


def comparison() -> int:
    return _run('comparison')
