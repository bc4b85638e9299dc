"""The nodes' console scripts: Ctrl-C or SIGTERM while the node's modules still load (rclpy and numpy
take seconds) ends the process quietly, as it does once the node spins (``common.spin_nodes``)."""

from __future__ import annotations

import importlib
import signal
import sys

__all__ = ['comparison', 'driver', 'estimator']


def _run(module: str) -> int:
    previous = signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    try:
        main = importlib.import_module(f'imu_velocity.nodes.{module}').main
    except KeyboardInterrupt:
        return 128 + signal.SIGINT
    finally:
        signal.signal(signal.SIGTERM, previous)
    return main()


def driver() -> int:
    return _run('driver')


def estimator() -> int:
    return _run('estimator')


def comparison() -> int:
    return _run('comparison')
