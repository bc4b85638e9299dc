"""Small pieces every node uses: QoS choice, diagnostics, spinning a node from main()."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions

from ..errors import ImuVelocityError

__all__ = ['EXECUTORS', 'EXECUTOR_ENV', 'declare_input_parameters', 'diagnostic_array', 'imu_qos', 'new_executor',
           'output_qos', 'spin_nodes']


def imu_qos(reliable: bool, depth: int) -> QoSProfile:
    """Sensor-data QoS (best effort, keep last) by default; reliable keep-all for lossless replays."""
    if not reliable:
        profile = QoSProfile(depth=depth)
        profile.reliability = qos_profile_sensor_data.reliability
        profile.durability = qos_profile_sensor_data.durability
        profile.history = HistoryPolicy.KEEP_LAST
        return profile
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL)


def declare_input_parameters(node: Node, on_time_jump: str) -> None:
    """What a node that takes the IMU stream declares about it: ``reliable`` (QoS), ``queue_depth`` and
    ``time_jump_reset_s`` (what a stamp that far behind the last one does: ``on_time_jump``)."""
    node.declare_parameter('reliable', False, ParameterDescriptor(
        read_only=True, description='reliable keep-all IMU subscription (lossless replays) instead of sensor data'))
    node.declare_parameter('queue_depth', 100, ParameterDescriptor(
        read_only=True, description='IMU subscription depth: 100 ms of samples at 1 kHz',
        integer_range=[IntegerRange(from_value=1, to_value=100000)]))
    node.declare_parameter('time_jump_reset_s', 1.0, ParameterDescriptor(
        description=f'a stamp this far behind the last one {on_time_jump} (bag loop, clock jump), s',
        floating_point_range=[FloatingPointRange(from_value=0.001, to_value=3600.0)]))


def output_qos(depth: int) -> QoSProfile:
    """What the nodes compute (odometry, velocity): reliable, keep last. A reliable publisher serves a
    best-effort subscriber too; a best-effort one serves no default-QoS subscriber (Nav2,
    robot_localization, most user code)."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def diagnostic_array(node: Node, name: str, level: bytes, message: str, values: dict[str, object]) -> DiagnosticArray:
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=node.get_name())
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    array = DiagnosticArray()
    array.header.stamp = node.get_clock().now().to_msg()
    array.status = [status]
    return array


EXECUTORS = ('events', 'single')
"""what :func:`new_executor` makes; the first is the default"""
EXECUTOR_ENV = 'IMU_VELOCITY_EXECUTOR'
"""one of :data:`EXECUTORS`: the executor the nodes' main() spins them on"""


def _executor_choice() -> str:
    choice = os.environ.get(EXECUTOR_ENV, EXECUTORS[0])
    if choice not in EXECUTORS:
        raise ImuVelocityError(f'{EXECUTOR_ENV}: expected {" or ".join(EXECUTORS)}, got {choice!r}')
    return choice


def new_executor(choice: str) -> Executor:
    """rclpy's events executor where it has one (Jazzy: ``rclpy.experimental``; its wait and dispatch are
    C++: a third less CPU a message at 1 kHz, README: Keeping up at 1 kHz), else, or with
    ``IMU_VELOCITY_EXECUTOR=single``, the single-threaded one."""
    if choice == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor()
    return SingleThreadedExecutor()


FLUSH_S = 0.5
"""after the nodes' close(), how long the executor keeps spinning so their last messages go out"""


def spin_nodes(factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None,
               stop_when: Callable[[Sequence[Node]], bool] | None = None, linger_s: float = 1.0) -> int:
    """Init rclpy, build the nodes, spin them on one executor until Ctrl-C / SIGTERM (or ``stop_when``).

    One single-threaded executor, rclpy's events executor where it has one (its multi-threaded one costs
    far more per callback than it gains here). SIGINT and SIGTERM only ask the loop to stop (rclpy's own
    handlers would invalidate the context first): on the way out every node's ``close()`` runs while the
    context is still valid (a recorder finishes its bag, the estimator publishes its last smoothed path, the
    comparison writes its report), each followed by a moment of spinning so those messages reach their
    subscribers, then the nodes are destroyed. A second signal while closing changes nothing.
    """
    try:
        choice = _executor_choice()
    except ImuVelocityError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    executor = new_executor(choice)
    code = 0
    try:
        for f in factories:
            nodes.append(f())
            executor.add_node(nodes[-1])
        stop_at = None
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
            if stop_when is not None and stop_when(nodes):
                stop_at = stop_at or time.monotonic()
                if time.monotonic() - stop_at >= linger_s:
                    break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ImuVelocityError, ParameterException) as exc:
        # a parameter out of its range or of the wrong type at start-up: one line, naming it
        print(f'error: {exc}', file=sys.stderr)
        code = 1
    finally:
        _close(nodes, executor)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


def _close(nodes: Sequence[Node], executor: Executor) -> None:
    """Close the nodes in pipeline order (driver, estimator, comparison, recorder), spinning after each,
    so what one publishes as it closes (the last smoothed path) reaches the next before it closes."""
    try:
        for n in nodes:
            close = getattr(n, 'close', None)
            if close is None:
                continue
            result = close()
            if result is not None:
                print(f'wrote {result}', file=sys.stderr)
            end = time.monotonic() + FLUSH_S
            while rclpy.ok() and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown(timeout_sec=1.0)
        for n in reversed(nodes):
            n.destroy_node()
        rclpy.try_shutdown()
