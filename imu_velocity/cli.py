"""``imu-velocity``: one console script, one subcommand per job.

The subcommands build the same config objects as the nodes, from the same
YAML files (``--config``, sections keyed by node name).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from . import __version__
from .config import CompareConfig, EstimatorConfig, load_config
from .errors import ImuVelocityError

__all__ = ['fill_block', 'main']

ESTIMATOR_NODE = 'velocity_estimator'
COMPARISON_NODE = 'integration_comparison'
DRIVER_NODE = 'imu_driver'


def _progress(label: str):
    state = {'last': 0.0, 'method': None}

    def report(method: str, fraction: float) -> None:
        now = time.monotonic()
        if method != state['method'] or fraction >= 1.0 or now - state['last'] > 1.0:
            state['last'], state['method'] = now, method
            print(f'  {label}: {method} {100 * fraction:5.1f} %', file=sys.stderr, flush=True)

    return report


def _configs(args: argparse.Namespace) -> tuple[CompareConfig, EstimatorConfig]:
    overrides = {}
    if args.imu_topic is not None:
        overrides['imu_topic'] = args.imu_topic
    if args.truth_topic is not None:
        overrides['truth_topic'] = args.truth_topic
    if args.truth_distance is not None:
        overrides['truth_distance'] = float(args.truth_distance)
    compare = load_config(CompareConfig, args.config, COMPARISON_NODE, overrides)
    est_overrides = {'initial_speed': float(args.initial_speed)} if args.initial_speed is not None else {}
    estimator = load_config(EstimatorConfig, args.config, ESTIMATOR_NODE, est_overrides)
    return compare, estimator


def _compare_one(bag: str, name: str, compare: CompareConfig, estimator: EstimatorConfig, out: Path,
                 figures: bool, odometry_bag: bool,
                 progress: bool) -> tuple[object | None, dict[str, str], str | None]:
    """One recording, start to finish: (result, its files, None) or (None, {}, the error). Nothing it
    raises stops the other recordings: an error this package does not expect is reported as one."""
    from .analysis import compare_recording
    from .bagio import read_recording_imu, read_recording_truth
    from .bagwriter import write_odometry_bag
    from .report import recording_folder, write_bag_outputs
    from .types import GroundTruth
    import numpy as np

    try:
        series = read_recording_imu(Path(bag), compare.imu_topic or None)
        for line in series.skipped:
            print(f'warning: {bag}: {line}', file=sys.stderr)
        if compare.truth_distance > 0:
            truth = GroundTruth(np.zeros(0), np.zeros((0, 2)), distance_m=compare.truth_distance)
        else:
            truth = read_recording_truth(Path(bag), compare.truth_topic or None)
        result = compare_recording(name, series, truth, compare, estimator, _progress(name) if progress else None)
        files = write_bag_outputs(result, out) if figures else {}
        if odometry_bag:
            target = out / recording_folder(name) / 'odometry'
            if target.exists():  # an earlier run's output, like the figures it sits beside
                shutil.rmtree(target)
            write_odometry_bag(target, result.paths.values())
            files['odometry'] = str(target.relative_to(out))
    except ImuVelocityError as exc:
        return None, {}, str(exc)
    except Exception as exc:  # noqa: BLE001 - one recording's failure must not lose the others
        return None, {}, (f'{bag}: unexpected {type(exc).__name__}: {exc} (a bug in imu_velocity: please '
                          'report it with this recording)')
    return result, files, None


def _recording_names(bags: Sequence[str]) -> list[str]:
    """Each recording's name in the report: its file name, with -2, -3, ... on repeats (two folders'
    ``drive.mcap`` must not write over each other's figures)."""
    names: list[str] = []
    for bag in bags:
        name = base = Path(bag).name
        k = 1
        while name in names:
            k += 1
            name = f'{base}-{k}'
        names.append(name)
    return names


class _OutLock:
    """One ``compare`` at a time per ``--out`` folder (an advisory lock on ``DIR/.lock``)."""

    def __init__(self, out: Path) -> None:
        import fcntl

        self.file = (out / '.lock').open('a+')
        try:
            fcntl.flock(self.file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.file.seek(0)
            holder = self.file.read().strip() or '?'
            self.file.close()
            raise ImuVelocityError(f'--out {out}: another imu-velocity compare (pid {holder}) is writing there; '
                                   'wait for it or choose another folder') from None
        self.file.seek(0)
        self.file.truncate()
        self.file.write(str(os.getpid()))
        self.file.flush()

    def release(self) -> None:
        self.file.close()


def _writable_folder(out: Path, option: str) -> Path:
    """``out``, created if need be, once a file could be written there: before any work, not after it."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f'.write-test-{os.getpid()}'
        probe.write_bytes(b'')
        probe.unlink()
    except OSError as exc:
        raise ImuVelocityError(f'{option} {out}: cannot write there: {exc.strerror or exc}') from exc
    return out


def _outcome(future, bag: str) -> tuple[object | None, dict[str, str], str | None]:
    """A worker's result; a worker that died (killed, out of memory) is that recording's error."""
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - BrokenProcessPool and whatever the pickling raises
        return None, {}, f'{bag}: its worker process failed ({type(exc).__name__}: {exc})'


def cmd_compare(args: argparse.Namespace) -> int:
    compare, estimator = _configs(args)
    if args.jobs is not None and args.jobs < 1:
        raise ImuVelocityError(f'--jobs: expected 1 or more, got {args.jobs}')
    out = _writable_folder(Path(args.out), '--out')
    lock = _OutLock(out)
    try:
        return _compare_all(args, compare, estimator, out)
    finally:
        lock.release()


def _compare_all(args: argparse.Namespace, compare: CompareConfig, estimator: EstimatorConfig, out: Path) -> int:
    from .report import format_table, write_report, write_summary

    jobs = min(args.jobs or os.cpu_count() or 1, len(args.bags))
    names = _recording_names(args.bags)
    work = [(bag, name, compare, estimator, out, not args.no_figures, args.odometry_bag, jobs == 1)
            for bag, name in zip(args.bags, names)]
    if jobs == 1:
        outcomes = (_compare_one(*w) for w in work)
    else:
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(jobs)
        outcomes = (_outcome(f, bag) for f, bag in zip([pool.submit(_compare_one, *w) for w in work], args.bags))
    results, files, errors = [], {}, []
    interrupted = False
    try:
        # in the order given, whatever the order they finish in: the same output as one job
        for name, (result, bag_files, error) in zip(names, outcomes):
            if error is not None:
                errors.append(error)
                print(f'error: {error}', file=sys.stderr)
                continue
            results.append(result)
            files[name] = bag_files
            print(format_table(result))
            print()
    except KeyboardInterrupt:
        interrupted = True
        errors.append(f'interrupted after {len(results) + len(errors)} of {len(args.bags)} recordings')
        print('interrupted: writing what is done', file=sys.stderr)
    finally:
        if jobs > 1:
            pool.shutdown(cancel_futures=True)
    complete = not errors
    if results or complete:
        write_report(results, files, out, errors)
        summary = write_summary(results, out, complete)
        print(f'summary: {summary}')
        print(f'report: {out / "report.md"}')
    if interrupted:
        return 130
    return 0 if complete else 1


def cmd_simulate(args: argparse.Namespace) -> int:
    from .bagwriter import write_bag
    from .mpu6050 import NoiseModel
    from .simulator import scenario, simulate

    if not args.rate > 0:
        raise ImuVelocityError(f'--rate: expected a sensor rate above 0 Hz, got {args.rate:g}')
    cases = _parse_cases(args.cases)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    noise = NoiseModel()
    for case in cases:
        sc = scenario(case)
        imu, truth = simulate(sc, args.rate, args.seed)
        target = out / sc.name
        if target.exists():
            if not args.force:
                raise ImuVelocityError(f'{target}: exists; use --force to regenerate')
            import shutil

            shutil.rmtree(target)
        g, a = sc.range_codes
        write_bag(target, imu, truth, accel_var=noise.accel_variance(44.0, a), gyro_var=noise.gyro_variance(42.0, g))
        size = sum(f.stat().st_size for f in target.iterdir())
        rows.append((sc, len(imu), imu.duration, truth.distance, size))
        print(f'{target}: {len(imu)} samples, {imu.duration:.1f} s, {truth.distance:.1f} m, {size / 1e6:.2f} MB')
    if args.readme:
        _write_bags_readme(out / 'README.md', rows, args.rate, args.seed)
    return 0


def _parse_cases(text: str) -> list[int]:
    """``1-16``, ``2,4,9``, ``1-3,7``: case numbers 1..16, each range low to high."""
    cases: list[int] = []
    for part in (p.strip() for p in text.split(',')):
        bounds = part.split('-')
        if not part or len(bounds) > 2 or not all(b.strip().isdigit() for b in bounds):
            raise ImuVelocityError(f'--cases: {part!r} is not a case number or a range such as 1-16 '
                                   f'(in {text!r})')
        lo, hi = int(bounds[0]), int(bounds[-1])
        if lo > hi:
            raise ImuVelocityError(f'--cases: {part!r} runs backwards; write {hi}-{lo}')
        cases.extend(range(lo, hi + 1))
    bad = [c for c in cases if not 1 <= c <= 16]
    if bad:
        raise ImuVelocityError(f'--cases: {bad} out of range 1..16')
    return cases


def _write_bags_readme(path: Path, rows, rate: float, seed: int) -> None:
    lines = ['# Simulated thesis cases', '',
             f'Generated by `imu-velocity simulate --out bags --cases 1-16 --rate {rate:g} --seed {seed} --readme`',
             '(seeded: the same command writes the same data). rosbag2 MCAP, zstd chunks; IMU',
             '(`sensor_msgs/Imu`, frame `imu_link`, gravity included) on `/imu/data_raw`, ground truth',
             '(`nav_msgs/Odometry`, `odom` -> `base_link`, 10 Hz) on `/ground_truth/odom`.', '',
             '| case | bag | route | surface | speed | range (gyro / accel) | max speed m/s | samples | duration s '
             '| truth distance m | size MB |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for sc, n, duration, distance, size in rows:
        rng = '±250 °/s / ±2 g' if sc.range == 'low' else '±2000 °/s / ±16 g'
        lines.append(f'| {sc.case} | `{sc.name}` | {sc.shape} | {sc.surface} | {sc.speed} | {rng} | '
                     f'{sc.max_speed_mps:.1f} | {n} | {duration:.1f} | {distance:.1f} | {size / 1e6:.2f} |')
    total = sum(r[4] for r in rows)
    lines += ['', f'Total: {total / 1e6:.2f} MB.', '']
    path.write_text('\n'.join(lines))


def cmd_convert(args: argparse.Namespace) -> int:
    from .bagio import read_recording_imu
    from .bagwriter import write_bag

    series = read_recording_imu(Path(args.input), args.imu_topic)
    write_bag(Path(args.output), series, imu_topic=args.topic, storage=args.storage)
    print(f'{args.output}: {len(series)} samples on {args.topic}')
    return 0


def cmd_noise(args: argparse.Namespace) -> int:
    """Allan deviation of a still recording, written as an estimator parameter file."""
    import yaml

    from .bagio import read_recording_imu
    from .noise import estimate_noise

    series = read_recording_imu(Path(args.bag), args.imu_topic)
    est = estimate_noise(series)
    print(f'{args.bag}: {len(series)} samples, {series.duration:.1f} s at {series.rate_hz:.1f} Hz')
    print(f'{"axis":<8} {"density":>12} {"bias instab.":>13} {"bias RW":>11} {"mean":>10}')
    for name, axes, unit in (('accel', est.accel, 'm/s^2'), ('gyro', est.gyro, 'rad/s')):
        for k, a in zip('xyz', axes):
            print(f'{name} {k:<2} {a.density:>12.3g} {a.bias_instability:>13.3g} {a.bias_random_walk:>11.3g} '
                  f'{a.mean:>10.4g}  ({unit})')
    params = est.estimator_parameters(args.inflate)
    nested: dict = {}
    for key, value in params.items():
        group, name = key.split('.')
        nested.setdefault(group, {})[name] = float(f'{value:.4g}')
    text = yaml.safe_dump({ESTIMATOR_NODE: {'ros__parameters': nested}}, sort_keys=False)
    if args.out:
        Path(args.out).write_text(f'# imu-velocity noise {args.bag} (inflate {args.inflate:g})\n' + text)
        print(f'wrote {args.out}')
    else:
        print(text)
    return 0


RESULTS_START = '<!-- results:start -->'
RESULTS_END = '<!-- results:end -->'


def results_table(summaries: Sequence[dict]) -> str:
    """Markdown table per recording: distance error per method, and the two Kalman paths' end errors."""
    methods = ('trapezoidal', 'triangles', 'kalman_thesis', 'kalman_forward', 'kalman')
    filters = ('kalman_forward', 'kalman')
    head = ('| recording | truth m | ' + ' | '.join(f'{m} dist err %' for m in methods) + ' | '
            + ' | '.join(f'{m} end err m (% of dist)' for m in filters) + ' | trapezoidal / kalman |')
    lines = [head, '|' + '---|' * (len(methods) + len(filters) + 3)]
    for summary in summaries:
        for bag in summary['bags']:
            truth = bag.get('truth')
            dist = truth.get('distance_m') if isinstance(truth, dict) else None
            if not isinstance(dist, (int, float)) or not dist > 0:
                continue  # nothing to score against
            ms = bag.get('methods') or {}
            errs = [ms.get(m, {}).get('distance_error_pct') for m in methods]
            ends = []
            for m in filters:
                end = ms.get(m, {}).get('end_error_m')
                ends.append('—' if end is None else f'{end:.1f} ({100 * end / dist:.1f} %)')
            ratio = '—'
            if errs[0] is not None and errs[-1] not in (None, 0):
                ratio = f'{abs(errs[0]) / abs(errs[-1]):.0f}x'
            cells = ['—' if e is None else f'{e:+.1f}' for e in errs]
            lines.append(f'| {bag["bag"]} | {dist:.0f} | ' + ' | '.join(cells) + ' | ' + ' | '.join(ends)
                         + f' | {ratio} |')
    return '\n'.join(lines)


def cmd_table(args: argparse.Namespace) -> int:
    import json

    summaries = []
    for path in args.summaries:
        try:
            summary = json.loads(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise ImuVelocityError(f'{path}: cannot read a summary.json: {exc}') from exc
        bags = summary.get('bags') if isinstance(summary, dict) else None
        if not isinstance(bags, list) or not all(isinstance(b, dict) and 'bag' in b for b in bags):
            raise ImuVelocityError(f'{path}: not a summary.json of imu-velocity compare: expected "bags", a list '
                                   'of recordings each with its "bag" name')
        summaries.append(summary)
    table = results_table(summaries)
    if not args.readme:
        print(table)
        return 0
    readme = Path(args.readme)
    fill_block(readme, RESULTS_START, RESULTS_END, table)
    print(f'{readme}: results table updated ({len(table.splitlines()) - 2} rows)')
    return 0


def fill_block(path: Path, start: str, end: str, text: str) -> None:
    """Replace what stands between the markers ``start`` and ``end`` of a file (a README table) with ``text``."""
    try:
        body = path.read_text()
    except OSError as exc:
        raise ImuVelocityError(f'{path}: cannot read the file to fill: {exc}') from exc
    if start not in body or end not in body:
        raise ImuVelocityError(f'{path}: no {start} ... {end} block to fill')
    before, rest = body.split(start, 1)
    _, after = rest.split(end, 1)
    path.write_text(f'{before}{start}\n{text}\n{end}{after}')


def _ros_args(args: argparse.Namespace) -> list[str]:
    ros = ['imu-velocity', '--ros-args']
    if args.config:
        ros += ['--params-file', str(args.config)]
    for item in args.param or []:
        ros += ['-p', item]
    return ros


def cmd_run(args: argparse.Namespace) -> int:
    """Driver + estimator (+ comparison, + recorder) in one process on one executor."""
    from .nodes.common import spin_nodes
    from .nodes.comparison import IntegrationComparisonNode
    from .nodes.driver import ImuDriverNode
    from .nodes.estimator import VelocityEstimatorNode
    from .nodes.recorder import RecorderNode

    factories = [ImuDriverNode, VelocityEstimatorNode]
    if args.compare:
        factories.append(IntegrationComparisonNode)
    if args.record:
        factories.append(lambda: RecorderNode(Path(args.record)))
    stop_when = (lambda nodes: nodes[0].finished) if args.until_done else None
    return spin_nodes(factories, _ros_args(args), stop_when, args.linger)


def cmd_record(args: argparse.Namespace) -> int:
    """Record the package's live topics to an MCAP bag until Ctrl-C / SIGTERM."""
    from .nodes.common import spin_nodes
    from .nodes.recorder import RecorderNode

    return spin_nodes([lambda: RecorderNode(Path(args.out))], ['imu-velocity'])


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='imu-velocity', description=__doc__.splitlines()[0])
    parser.add_argument('--version', action='version', version=__version__)
    sub = parser.add_subparsers(dest='command', required=True)

    p = sub.add_parser('compare', help='trapezoidal, repeated triangles and Kalman on recorded bags')
    p.add_argument('bags', nargs='+', metavar='BAG', help='rosbag2 folder/.mcap/.db3, ROS 1 .bag, thesis .txt, .csv')
    p.add_argument('--out', required=True, help='output folder (summary.json, report.md, figures)')
    p.add_argument('--imu-topic')
    p.add_argument('--truth-topic')
    p.add_argument('--truth-distance', type=float, metavar='METRES', help='route length when there is no truth')
    p.add_argument('--initial-speed', type=float, metavar='MPS', help='forward speed at the first sample')
    p.add_argument('--config', help='ROS 2 parameter YAML (velocity_estimator, integration_comparison sections)')
    p.add_argument('--no-figures', action='store_true', help='skip figures and per-sample CSV')
    p.add_argument('--odometry-bag', action='store_true',
                   help='also write every method\'s path as nav_msgs/Odometry (OUT/<recording>/odometry, MCAP)')
    p.add_argument('--jobs', type=int, metavar='N',
                   help='recordings compared at once, each in a process of its own (default: the number of cores)')
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser('simulate', help='generate the 16 thesis cases as bags')
    p.add_argument('--out', required=True)
    p.add_argument('--cases', default='1-16', help='e.g. 1-16 or 2,4,9')
    p.add_argument('--rate', type=float, default=100.0, help='sensor rate, Hz')
    p.add_argument('--seed', type=int, default=1)
    p.add_argument('--readme', action='store_true', help='write OUT/README.md with the table of cases')
    p.add_argument('--force', action='store_true', help='replace existing bags')
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser('convert', help='thesis .txt / .csv (or another bag) to a bag')
    p.add_argument('input')
    p.add_argument('output')
    p.add_argument('--imu-topic', help='IMU topic of an input bag')
    p.add_argument('--topic', default='/imu/data_raw', help='IMU topic in the output bag')
    p.add_argument('--storage', default='mcap', choices=('mcap', 'sqlite3'))
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser('noise', help='sensor noise (Allan deviation) of a still recording, as estimator config')
    p.add_argument('bag')
    p.add_argument('--imu-topic')
    p.add_argument('--out', help='parameter YAML to write (default: print it)')
    p.add_argument('--inflate', type=float, default=1.0,
                   help='multiply the white-noise densities (a still bench has no road vibration)')
    p.set_defaults(func=cmd_noise)

    p = sub.add_parser('table', help='markdown results table from summary.json files (optionally into README)')
    p.add_argument('summaries', nargs='+')
    p.add_argument('--readme', help='replace the results block of this README')
    p.set_defaults(func=cmd_table)

    p = sub.add_parser('run', help='driver + estimator (+ comparison) in one process')
    p.add_argument('--config', help='ROS 2 parameter YAML (sections imu_driver, velocity_estimator, ...)')
    p.add_argument('-p', '--param', action='append', metavar='NODE:NAME:=VALUE',
                   help='parameter override, e.g. imu_driver:source:=bag (repeatable)')
    p.add_argument('--compare', action='store_true', help='also run integration_comparison')
    p.add_argument('--record', metavar='OUT', help='record the live topics to this MCAP bag')
    p.add_argument('--until-done', action='store_true', help='stop when a bag/sim replay has finished')
    p.add_argument('--linger', type=float, default=1.0, help='seconds to keep spinning after the replay ends')
    p.set_defaults(func=cmd_run)

    p = sub.add_parser('record', help='record the package topics to an MCAP bag until Ctrl-C')
    p.add_argument('out')
    p.set_defaults(func=cmd_record)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ImuVelocityError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
