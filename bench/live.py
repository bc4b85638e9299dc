"""Keeping up at the MPU-6050's 1 kHz: the estimator node beside a bare rclpy echo node.

Three processes per run over DDS (loopback, a domain of this run's own):
a publisher sending sensor_msgs/Imu at 1 kHz (a simulated drive, stamped at
publish time), the node under test, and a collector timing each Odometry
against the stamp of the Imu it answers. The estimator and the echo node
(subscribe Imu -> publish Odometry, nothing else) are measured the same way
in the same run. Prints a table and, last, one JSON line:
{"rate_hz", "messages", "smoothing", "estimator_executor", "echo_executor", "estimator_drops",
 "estimator_p50_ms", "estimator_p99_ms", "echo_drops", "echo_p50_ms", "echo_p99_ms", "p99_ratio",
 "estimator_cpu_us_per_msg", "echo_cpu_us_per_msg", "cpu_ratio", "estimator_max_hz", "echo_max_hz"}
(``smoothing``: whether the estimator ran its stop-by-stop smoother process, ``--smoothing``;
off by default, as in the node. ``*_executor``: what each node spins on, ``--executor`` (the
estimator's: ``events``, its main()'s default, or ``single``) and ``--echo-executor`` (``single``,
rclpy.spin's own, by default). ``*_cpu_us_per_msg``: the node's CPU time (user + system, its
smoother worker included) while the messages came, per message sent, from /proc: steadier than a p99
on a shared machine. ``*_max_hz``: with ``--sweep``, the highest rate each node held with < 0.1 % drops;
null without.)
Targets (issues 3 and 10): 0 drops, estimator p99 <= 2 ms, p99 no worse than 1.2 x the echo node's,
``estimator_cpu_us_per_msg`` <= 1.3 x ``echo_cpu_us_per_msg``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROLE_ENV = 'IMU_VELOCITY_BENCH_ROLE'


def qos():
    from imu_velocity.nodes.common import imu_qos

    return imu_qos(False, 1000)


def run_publisher(rate: float, seconds: float, warmup: float) -> None:
    import rclpy
    from sensor_msgs.msg import Imu

    from imu_velocity.conversions import imu_to_msg
    from imu_velocity.simulator import simulate

    imu, _ = simulate(4, rate_hz=rate, seed=3)
    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    pub = node.create_publisher(Imu, 'imu/data_raw', qos())
    # the node under test is up once it subscribes (the estimator loads its compiled code and starts its
    # smoother process first); then a moment more for discovery to settle
    deadline = time.monotonic() + 120.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(warmup)
    print('publishing', flush=True)
    period = 1.0 / rate
    n = int(seconds * rate)
    start = time.perf_counter()
    for i in range(n):
        left = start + i * period - time.perf_counter()
        if left > 0:
            time.sleep(left)  # no busy-wait: the cores are for the nodes being measured
        k = i % len(imu)
        pub.publish(imu_to_msg(time.time(), imu.accel[k], imu.gyro[k], 'imu_link', 1e-4, 1e-6))
    print(json.dumps({'sent': n}), flush=True)
    time.sleep(1.0)
    node.destroy_node()
    rclpy.try_shutdown()


def run_echo(executor: str) -> None:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import ExternalShutdownException
    from sensor_msgs.msg import Imu

    from imu_velocity.nodes.common import new_executor

    rclpy.init()
    node = rclpy.create_node('bench_echo')
    pub = node.create_publisher(Odometry, 'odom', qos())

    def on_imu(msg: Imu) -> None:
        out = Odometry()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = 'odom'
        out.child_frame_id = 'base_link'
        pub.publish(out)

    node.create_subscription(Imu, 'imu/data_raw', on_imu, qos())
    try:
        spinner = new_executor(executor)
        spinner.add_node(node)
        while rclpy.ok():
            # as the package's nodes spin: the events executor's spin() busy-loops in rclpy 7.1.6
            spinner.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    rclpy.try_shutdown()


def run_collector(out: Path, seconds: float) -> None:
    import rclpy
    from nav_msgs.msg import Odometry

    rclpy.init()
    node = rclpy.create_node('bench_collector')
    latencies: list[float] = []
    last = [math.inf]

    def on_odom(msg: Odometry) -> None:
        sent = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        latencies.append(time.time() - sent)
        last[0] = time.monotonic()

    node.create_subscription(Odometry, 'odom', on_odom, qos())
    # until the stream has ended (2 s without a message), or at most ``seconds``
    end = time.monotonic() + seconds
    while time.monotonic() < end and time.monotonic() - last[0] < 2.0:
        rclpy.spin_once(node, timeout_sec=0.05)
    np.save(out, np.array(latencies))
    node.destroy_node()
    rclpy.try_shutdown()


def spawn(role: str, *args: str, env=None) -> subprocess.Popen:
    e = dict(os.environ if env is None else env)
    e[ROLE_ENV] = role
    return subprocess.Popen([sys.executable, __file__, *args], env=e, stdout=subprocess.PIPE, text=True)


def cpu_seconds(pid: int) -> float:
    """CPU time (user + system) so far of a process and every process below it (the smoother worker)."""
    tick = os.sysconf('SC_CLK_TCK')
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        try:
            fields = Path(f'/proc/{p}/stat').read_text().rsplit(')', 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
            for task in Path(f'/proc/{p}/task').iterdir():
                todo += [int(c) for c in (task / 'children').read_text().split()]
        except (OSError, IndexError, ValueError):
            continue
    return total


def measure(subject: str, args: argparse.Namespace, tmp: Path) -> dict:
    from imu_velocity.nodes.common import EXECUTOR_ENV

    env = {**os.environ, EXECUTOR_ENV: args.executor}
    if subject == 'estimator':
        ros_args = ['--ros-args', '-p', f'smoothing.live:={str(args.smoothing).lower()}']
        node = subprocess.Popen([str(Path(sys.executable).with_name('velocity_estimator')), *ros_args], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    else:
        node = spawn('echo', args.echo_executor, env=env)
    out = tmp / f'{subject}.npy'
    total = args.warmup + args.seconds + 120.0  # the node's start-up (its compiled code loaded) included
    collector = spawn('collector', str(out), str(total), env=env)
    publisher = spawn('publisher', str(args.rate), str(args.seconds), str(args.warmup), env=env)
    # the node's start-up is not what is measured: from the first message on
    if publisher.stdout.readline().strip() != 'publishing':
        raise RuntimeError(f'{subject}: the publisher did not start')
    cpu_start = cpu_seconds(node.pid)
    sent = json.loads(publisher.communicate(timeout=total + 150)[0].strip().splitlines()[-1])['sent']
    collector.wait(timeout=total + 150)
    cpu = cpu_seconds(node.pid) - cpu_start
    node.terminate()
    try:
        node.wait(timeout=10)
    except subprocess.TimeoutExpired:
        node.kill()
        node.wait()
    lat = np.load(out) * 1e3
    return {'sent': sent, 'received': int(lat.size), 'drops': int(sent - lat.size),
            'cpu_us_per_msg': 1e6 * cpu / max(sent, 1),
            'p50_ms': float(np.percentile(lat, 50)) if lat.size else float('nan'),
            'p99_ms': float(np.percentile(lat, 99)) if lat.size else float('nan')}


HELD_DROPS = 0.001
"""a rate is held with fewer drops than this fraction of the messages"""


def max_rate_held(subject: str, args: argparse.Namespace, at_rate: dict, tmp: Path) -> float | None:
    """The highest of ``--rate`` and the ``--sweep`` rates (ascending, up to the first one missed) at which
    ``subject`` drops fewer than :data:`HELD_DROPS` of the messages; None if not even ``--rate``."""
    held = None
    for rate in [args.rate] + [float(r) for r in args.sweep.split(',')]:
        result = at_rate if rate == args.rate else measure(subject, argparse.Namespace(**{**vars(args), 'rate': rate}),
                                                           tmp)
        print(f'{subject} at {rate:g} Hz: {result["drops"]} of {result["sent"]} dropped', flush=True)
        if result['drops'] >= HELD_DROPS * result['sent']:
            break
        held = rate
    return held


def main() -> int:
    role = os.environ.get(ROLE_ENV)
    if role == 'publisher':
        run_publisher(float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]))
        return 0
    if role == 'echo':
        run_echo(sys.argv[1])
        return 0
    if role == 'collector':
        run_collector(Path(sys.argv[1]), float(sys.argv[2]))
        return 0
    from imu_velocity.nodes.common import EXECUTORS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--warmup', type=float, default=3.0, help='discovery time before publishing')
    parser.add_argument('--domain', type=int, default=90 + os.getpid() % 10)
    parser.add_argument('--smoothing', action='store_true',
                        help='run the estimator with its stop-by-stop smoother process (smoothing.live)')
    parser.add_argument('--sweep', default='', metavar='RATES',
                        help="also each node at these rates, e.g. '1500,2000,3000' (Hz, ascending), for "
                             "*_max_hz: the highest held with < 0.1 %% drops, the run's --rate included")
    parser.add_argument('--executor', choices=EXECUTORS, default='events',
                        help="the estimator's (IMU_VELOCITY_EXECUTOR; its default: events)")
    parser.add_argument('--echo-executor', choices=EXECUTORS, default='single',
                        help="the echo node's (default: rclpy.spin's own, single-threaded)")
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(args.domain)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        results = {s: measure(s, args, Path(tmp)) for s in ('echo', 'estimator')}
        max_hz = {s: max_rate_held(s, args, results[s], Path(tmp)) for s in results} if args.sweep else {}
    print(f'{"node":<10} {"sent":>7} {"received":>9} {"drops":>6} {"p50 ms":>8} {"p99 ms":>8}')
    for name, r in results.items():
        print(f'{name:<10} {r["sent"]:>7} {r["received"]:>9} {r["drops"]:>6} {r["p50_ms"]:>8.3f} {r["p99_ms"]:>8.3f}')
    est, echo = results['estimator'], results['echo']
    summary = {'rate_hz': args.rate, 'messages': est['sent'], 'smoothing': args.smoothing,
               'estimator_executor': args.executor, 'echo_executor': args.echo_executor,
               'estimator_drops': est['drops'], 'estimator_p50_ms': round(est['p50_ms'], 4),
               'estimator_p99_ms': round(est['p99_ms'], 4), 'echo_drops': echo['drops'],
               'echo_p50_ms': round(echo['p50_ms'], 4), 'echo_p99_ms': round(echo['p99_ms'], 4),
               'p99_ratio': round(est['p99_ms'] / echo['p99_ms'], 3) if echo['p99_ms'] > 0 else None,
               'estimator_cpu_us_per_msg': round(est['cpu_us_per_msg'], 1),
               'echo_cpu_us_per_msg': round(echo['cpu_us_per_msg'], 1),
               'cpu_ratio': round(est['cpu_us_per_msg'] / echo['cpu_us_per_msg'], 2) if echo['cpu_us_per_msg'] else None,
               'estimator_max_hz': max_hz.get('estimator'), 'echo_max_hz': max_hz.get('echo')}
    print(json.dumps(summary))
    return 0


if __name__ == '__main__':
    sys.exit(main())
