from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / 'shared' / 'data'
BAGS = REPO / 'bags'


@pytest.fixture(scope='session')
def bench():
    """Loads a benchmark script of ``bench/`` by name, for the small samples of it ``make test`` runs."""
    def load(name: str) -> ModuleType:
        spec = importlib.util.spec_from_file_location(f'{name}_bench', REPO / 'bench' / f'{name}.py')
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    return load


@pytest.fixture(scope='session')
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f'real recordings not available: {SHARED_DATA} is absent')
    return SHARED_DATA


# DDS discovery only works on this machine's loopback, and each run gets its own domain so that
# parallel runs never see each other's topics. Set before any rclpy context exists.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# Domains 0..101 keep DDS ports below Linux's ephemeral range (ROS 2 docs); 0 is left to people.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))


class RosHarness:
    """A private rclpy context; every node spins on its own executor in its own thread.

    That is how separate processes behave: a busy node (a fast timer, a
    blocked reliable publisher) never starves the node that receives from it.
    Tests wait on predicates.
    """

    def __init__(self, domain_id: int | None = None) -> None:
        import rclpy

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.nodes = []
        self.executors = []
        self.threads = []

    def add(self, node):
        import threading

        from rclpy.executors import SingleThreadedExecutor

        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(node)
        thread = threading.Thread(target=self._spin, args=(executor,), daemon=True)
        self.nodes.append(node)
        self.executors.append(executor)
        self.threads.append(thread)
        thread.start()
        return node

    @staticmethod
    def _spin(executor) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            executor.spin()
        except (ExternalShutdownException, RuntimeError):
            pass

    def node(self, name: str):
        return self.add(self.rclpy.create_node(name, context=self.context))

    def spin_until(self, predicate, timeout: float = 10.0) -> bool:
        import time

        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            time.sleep(0.005)
        return bool(predicate())

    def call(self, client, request, timeout: float = 5.0):
        assert client.wait_for_service(timeout_sec=timeout)
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout)
        return future.result()

    def close(self) -> None:
        for executor in self.executors:
            executor.shutdown(timeout_sec=2.0)
        for node in self.nodes:
            node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)
        for thread in self.threads:
            thread.join(timeout=2.0)


@pytest.fixture
def ros():
    harness = RosHarness()
    yield harness
    harness.close()


@pytest.fixture
def isolated_ros(monkeypatch):
    """A harness on a domain of its own, set in the environment for child processes too.

    Nodes left over by earlier tests in this process (a constructor that
    raised, say) can keep reliable readers alive in the shared domain; a
    reliable keep-all writer then waits on them. Multi-process tests start
    clean.
    """
    domain = 1 + (int(os.environ['ROS_DOMAIN_ID']) + 49) % 100
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    harness = RosHarness(domain)
    yield harness
    harness.close()
