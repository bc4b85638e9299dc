"""``imu-velocity``: one console script, one subcommand per job.

The subcommands build the same config objects as the nodes, from the same
YAML files (``--config``, sections keyed by node name).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from . import __version__
from .batch import DEBUG_ENV, OutLock, compare_all, writable_folder
from .config import CompareConfig, EstimatorConfig
from .errors import ImuVelocityError, interruption
from .parameter_files import load_config

__all__ = ['fill_block', 'main']

ESTIMATOR_NODE = 'velocity_estimator'
COMPARISON_NODE = 'integration_comparison'
DRIVER_NODE = 'imu_driver'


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


def cmd_compare(args: argparse.Namespace) -> int:
    compare, estimator = _configs(args)
    if args.jobs is not None and args.jobs < 1:
        raise ImuVelocityError(f'--jobs: expected 1 or more, got {args.jobs}')
    out = writable_folder(Path(args.out), '--out')
    lock = OutLock(out)
    try:
        return compare_all(args.bags, compare, estimator, out, jobs=args.jobs, figures=not args.no_figures,
                           odometry_bag=args.odometry_bag)
    finally:
        lock.release()


def cmd_simulate(args: argparse.Namespace) -> int:
    from .bagwriter import write_bag
    from .importers import write_thesis_txt
    from .mpu6050 import MAX_SAMPLE_RATE_HZ, NoiseModel
    from .sensor_model import dlpf_for_rate
    from .simulator import DEFAULT_SEED, scenario, simulate

    seed = DEFAULT_SEED if args.seed is None else args.seed
    if not 0 < args.rate <= MAX_SAMPLE_RATE_HZ:
        raise ImuVelocityError(f'--rate: expected a sensor rate above 0 Hz and at most {MAX_SAMPLE_RATE_HZ:g} Hz '
                               f'(the MPU-6050\'s highest sample rate), got {args.rate:g}')
    cases = _parse_cases(args.cases)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text_out = Path(args.thesis_txt) if args.thesis_txt else None
    if text_out is not None:
        text_out.mkdir(parents=True, exist_ok=True)
    rows = []
    noise = NoiseModel()
    bandwidth = dlpf_for_rate(args.rate)
    for case in cases:
        sc = scenario(case)
        imu, truth = simulate(sc, args.rate, seed)
        target = out / sc.name
        if target.exists():
            if not args.force:
                raise ImuVelocityError(f'{target}: exists; use --force to regenerate')
            import shutil

            shutil.rmtree(target)
        g, a = sc.range_codes
        write_bag(target, imu, truth, accel_var=noise.accel_variance(bandwidth, a),
                  gyro_var=noise.gyro_variance(bandwidth, g))
        size = sum(f.stat().st_size for f in target.iterdir())
        rows.append((sc, len(imu), imu.duration, truth.distance, size))
        print(f'{target}: {len(imu)} samples, {imu.duration:.1f} s, {truth.distance:.1f} m, {size / 1e6:.2f} MB')
        if text_out is not None:
            text = write_thesis_txt(text_out / f'{sc.file_stem}.txt', imu, g, a)
            text.with_name(f'{sc.file_stem}.truth.yaml').write_text(
                f'# {sc.name}, simulated with seed {seed}\ntruth_distance_m: {truth.distance:.3f}\n')
            print(f'{text}: the thesis logger\'s text file of {sc.name}')
    if args.readme:
        _write_bags_readme(out / 'README.md', rows, args.cases, args.rate, seed, text_out)
    return 0


def _parse_cases(text: str) -> list[int]:
    """``1-17``, ``2,4,9``, ``1-3,7``: case numbers 1..17, each range low to high."""
    from .simulator import URBAN_CASE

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
    bad = [c for c in cases if not 1 <= c <= URBAN_CASE]
    if bad:
        raise ImuVelocityError(f'--cases: {bad} out of range 1..{URBAN_CASE}')
    return cases


def _write_bags_readme(path: Path, rows, cases: str, rate: float, seed: int, text_out: Path | None) -> None:
    text = f' --thesis-txt {text_out}' if text_out is not None else ''
    lines = ['# Simulated cases', '',
             f'Generated by `imu-velocity simulate --out {path.parent} --cases {cases} --rate {rate:g} --seed {seed}'
             f'{text} --readme` (`make bags`; seeded: the same command writes the same data). Cases 1-16 are the',
             "thesis's, 17 a longer urban route with stops at junctions, the engine idling. rosbag2 MCAP, zstd",
             'chunks; IMU (`sensor_msgs/Imu`, frame `imu_link`, gravity included) on `/imu/data_raw`, ground',
             'truth (`nav_msgs/Odometry`, `odom` -> `base_link`, 10 Hz) on `/ground_truth/odom`.'
             + (f' The same samples as the thesis logger wrote them: `{text_out}/G{{g}}A{{a}}R{{r}}.txt`, each with'
                ' a `.truth.yaml` of its route length.' if text_out is not None else ''), '',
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
        try:
            Path(args.out).write_text(f'# imu-velocity noise {args.bag} (inflate {args.inflate:g})\n' + text)
        except OSError as exc:
            raise ImuVelocityError(f'--out {args.out}: cannot write the parameter file: {exc.strerror or exc}') from exc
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
            if not isinstance(dist, (int, float)) or isinstance(dist, bool) or not dist > 0:
                print(f'note: {bag["bag"]}: no truth distance (truth.distance_m), left out of the table',
                      file=sys.stderr)
                continue
            ms = bag.get('methods') if isinstance(bag.get('methods'), dict) else {}
            errs = [_figure(ms, m, 'distance_error_pct') for m in methods]
            ends = []
            for m in filters:
                end = _figure(ms, m, 'end_error_m')
                ends.append('—' if end is None else f'{end:.1f} ({100 * end / dist:.1f} %)')
            ratio = '—'
            if errs[0] is not None and errs[-1] not in (None, 0):
                ratio = f'{abs(errs[0]) / abs(errs[-1]):.0f}x'
            cells = ['—' if e is None else f'{e:+.1f}' for e in errs]
            lines.append(f'| {bag["bag"]} | {dist:.0f} | ' + ' | '.join(cells) + ' | ' + ' | '.join(ends)
                         + f' | {ratio} |')
    return '\n'.join(lines)


def _figure(methods: dict, method: str, key: str) -> float | None:
    """One method's figure from a summary's ``methods``, or None where it is missing or not a number."""
    entry = methods.get(method)
    value = entry.get(key) if isinstance(entry, dict) else None
    return value if isinstance(value, (int, float)) and not isinstance(value, bool) else None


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
    parser.add_argument('--debug', action='store_true', help='show the traceback of an error, and stop at it')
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

    p = sub.add_parser('simulate', help='generate the 16 thesis cases (and the urban route, 17) as bags')
    p.add_argument('--out', required=True)
    p.add_argument('--cases', default='1-17', help='e.g. 1-17, 1-16 (the thesis\'s) or 2,4,9')
    p.add_argument('--thesis-txt', metavar='DIR',
                   help='also write each case as the thesis logger wrote it (DIR/G{g}A{a}R{r}.txt, with a '
                        '.truth.yaml of its route length)')
    p.add_argument('--rate', type=float, default=100.0, help='sensor rate, Hz')
    p.add_argument('--seed', type=int, help='the seed of the car, the sensor and every random process (default: '
                   'the bundled cases\' own, imu_velocity.simulator.DEFAULT_SEED)')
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
    if args.debug:
        os.environ[DEBUG_ENV] = '1'  # the compare workers inherit it
    try:
        return int(args.func(args) or 0)
    except ImuVelocityError as exc:
        if args.debug:
            raise
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - never a traceback unless asked for
        if interruption(exc) is not None:
            print('interrupted', file=sys.stderr)
            return 130
        if args.debug:
            raise
        print(f'error: unexpected {type(exc).__name__}: {exc} (a bug in imu_velocity: --debug shows where)',
              file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
