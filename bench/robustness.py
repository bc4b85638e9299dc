"""Robustness suite (issue 9): every shared car drive, as recorded and under each class of change.

    python bench/robustness.py [--data ../shared/data] [--drives A,B] [--changes X,Y] [--jobs N]
                               [--config YAML] [--set NAME=VALUE] [--readme README.md] [--seed 1]
                               [--json-rows ROWS.json | --from-rows ROWS.json]

Runs `kalman` (smoothed) and `kalman_forward` (causal, the node's odom) on each case with one
configuration for all cars, prints a table of distance errors and, last, one line of JSON:
``{"cases", "kalman_median_pct", "kalman_max_pct", "forward_median_pct", "forward_max_pct", "diverged"}``
(diverged: a case where either filter's speed went above twice the truth's maximum + 5 m/s).
Drives that start moving are run with ``--initial-speed`` = their first truth speed.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from imu_velocity.analysis import compare_recording  # noqa: E402
from imu_velocity.bagio import read_recording_imu, read_recording_truth  # noqa: E402
from imu_velocity.cli import fill_block  # noqa: E402
from imu_velocity.config import CompareConfig, EstimatorConfig  # noqa: E402
from imu_velocity.parameter_files import load_config, parse_parameter_yaml  # noqa: E402
from imu_velocity.path_score import MOVING_MPS  # noqa: E402
from imu_velocity.errors import ImuVelocityError  # noqa: E402
from imu_velocity.perturbations import PERTURBATIONS, change_named  # noqa: E402

CAR_DRIVES = ('rtklib_drive0708', 'wid_trial02', 'wid_trial03', 'wid_trial04', 'wid_trial07', 'neu_aaronpan_drive')
FILTERS = ('kalman', 'kalman_forward')
TABLE_START = '<!-- robustness:start -->'
TABLE_END = '<!-- robustness:end -->'
BAR_START = '<!-- robustness-bar:start -->'
BAR_END = '<!-- robustness-bar:end -->'


def _load(data: Path, drive: str):
    series = read_recording_imu(data / drive)
    truth = read_recording_truth(data / drive)
    return series, truth


def case_recording(data: Path, drive: str, change: str, seed: int = 1):
    """A case's (series, truth): the drive as recorded or rewritten with ``change``, seeded by the seed, the drive
    and the change."""
    series, truth = _load(data, drive)
    if change != 'as_recorded':
        rng = np.random.default_rng([seed, CAR_DRIVES.index(drive) if drive in CAR_DRIVES else 99,
                                     list(PERTURBATIONS).index(change) if change in PERTURBATIONS else 99])
        series, truth = change_named(change)(series, truth, rng)
    return series, truth


def run_case(args: tuple[str, str, str, int, str | None, dict]) -> dict:
    data, drive, change, seed, config_path, overrides = args
    series, truth = case_recording(Path(data), drive, change, seed)
    estimator = load_config(EstimatorConfig, config_path, 'velocity_estimator', overrides)
    initial = float(truth.speed[0]) if truth.speed is not None and truth.speed.size else 0.0
    if initial > 0.3:
        estimator = replace(estimator, initial_speed=round(initial, 2))
    result = compare_recording(f'{drive}/{change}', series, truth, CompareConfig(), estimator, methods=FILTERS,
                               keep_paths=False)
    limit = 2.0 * float(np.max(truth.speed)) + 5.0 if truth.speed is not None else float('inf')
    row = {'drive': drive, 'change': change, 'rate_hz': round(series.rate_hz, 1),
           'initial_speed': estimator.initial_speed}
    for method in FILTERS:
        row[method] = result.scores[method].distance_error_pct
        row[f'{method}_max_speed'] = result.scores[method].max_speed_mps
        row[f'{method}_stood_while_moving_s'] = result.scores[method].stood_while_moving_s
    row['diverged'] = any(row[f'{m}_max_speed'] > limit for m in FILTERS)
    return row


def run_cases(cases: list[tuple], jobs: int) -> list[dict]:
    """:func:`run_case` on each case, ``jobs`` at a time, rows in the cases' order."""
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as pool:
            return list(pool.map(run_case, cases))
    return [run_case(c) for c in cases]


def parameter_overrides(items: list[str]) -> dict:
    """``--set NAME=VALUE`` items as estimator parameter overrides (YAML values)."""
    overrides = {}
    for item in items:
        name, _, value = item.partition('=')
        overrides[name] = parse_parameter_yaml(value)
    return overrides


def table(rows: list[dict]) -> str:
    changes = list(dict.fromkeys(r['change'] for r in rows))
    drives = list(dict.fromkeys(r['drive'] for r in rows))
    by = {(r['drive'], r['change']): r for r in rows}
    lines = ['| drive | ' + ' | '.join(changes) + ' |', '|---|' + '---|' * len(changes)]
    for drive in drives:
        cells = []
        for change in changes:
            r = by.get((drive, change))
            if r is None:
                cells.append('—')
                continue
            flag = ' ✗' if r['diverged'] else ''
            cells.append(f'{_fmt(r["kalman"])} / {_fmt(r["kalman_forward"])}{flag}')
        lines.append(f'| {drive} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _fmt(value: float | None) -> str:
    return '—' if value is None else f'{value:+.1f}'


def summary(rows: list[dict]) -> dict:
    def stats(method: str) -> tuple[float, float]:
        errors = [abs(r[method]) if r[method] is not None else float('inf') for r in rows]
        return round(statistics.median(errors), 2), round(max(errors), 2)

    k_med, k_max = stats('kalman')
    f_med, f_max = stats('kalman_forward')
    return {'cases': len(rows), 'kalman_median_pct': k_med, 'kalman_max_pct': k_max,
            'forward_median_pct': f_med, 'forward_max_pct': f_max,
            'diverged': sum(bool(r['diverged']) for r in rows)}


MOVING_START = ('neu_aaronpan_drive',)
"""shared drives that start moving: their as-recorded bar is 5 %, not 3 %"""


def bar_lines(rows: list[dict]) -> str:
    """The suite read against issue 9's bar, one line per clause (what the table shows, counted)."""
    s = summary(rows)
    recorded = [r for r in rows if r['change'] == 'as_recorded']

    def verdict(ok: bool) -> str:
        return 'met' if ok else '**not met**'

    lines = []
    for drive_set, limit in ((lambda d: d not in MOVING_START, 3.0), (lambda d: d in MOVING_START, 5.0)):
        chosen = [r for r in recorded if drive_set(r['drive'])]
        if chosen:
            cells = ', '.join(f'{r["drive"]} {_fmt(r["kalman"])} %' for r in chosen)
            ok = all(r['kalman'] is not None and abs(r['kalman']) <= limit for r in chosen)
            lines.append(f'- as recorded, `kalman` ≤ {limit:g} % each: {cells} — {verdict(ok)}')
    lines.append(f'- all {s["cases"]} cases, `kalman` median ≤ 3 %: {s["kalman_median_pct"]:.2f} % — '
                 f'{verdict(s["kalman_median_pct"] <= 3.0)}; maximum ≤ 10 %: {s["kalman_max_pct"]:.1f} % — '
                 f'{verdict(s["kalman_max_pct"] <= 10.0)}')
    lines.append(f'- `kalman_forward` (the live `odom`) median ≤ 6 %: {s["forward_median_pct"]:.2f} % — '
                 f'{verdict(s["forward_median_pct"] <= 6.0)} (maximum {s["forward_max_pct"]:.1f} %)')
    diverged = [f'{r["drive"]}/{r["change"]}' for r in rows if r['diverged']]
    lines.append(f'- no speed above twice the truth\'s maximum + 5 m/s: {len(diverged)} case(s)'
                 + (f' ({", ".join(diverged)})' if diverged else '') + f' — {verdict(not diverged)}')
    key = 'kalman_forward_stood_while_moving_s'
    if any(key in r for r in rows):
        stood = sorted(((r.get(key) or 0.0, f'{r["drive"]}/{r["change"]}') for r in rows), reverse=True)
        worst = ', '.join(f'{name} {seconds:.1f} s' for seconds, name in stood[:3] if seconds > 0)
        cases = sum(seconds > 0 for seconds, _ in stood)
        lines.append(f'- no stop declared while moving ≥ {MOVING_MPS:g} m/s (the live `kalman_forward`\'s still '
                     f'flags against the truth\'s speed): {cases} case(s), {sum(x for x, _ in stood):.1f} s in all'
                     + (f' (most: {worst})' if worst else '') + f' — {verdict(not cases)}')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', default=str(ROOT.parent / 'shared' / 'data'))
    parser.add_argument('--drives', default=','.join(CAR_DRIVES))
    parser.add_argument('--changes', default=','.join(['as_recorded', *PERTURBATIONS]))
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--config', default=None, help='estimator parameter file (velocity_estimator)')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='an estimator parameter over the config (YAML value), e.g. still.window_s=0.5')
    parser.add_argument('--json-rows', default=None, help='also write every row to this JSON file')
    parser.add_argument('--readme', default=None, help=f'fill the {TABLE_START} block of this file')
    parser.add_argument('--from-rows', default=None, metavar='ROWS.json',
                        help='run nothing: table, bar and JSON from the rows of an earlier --json-rows run')
    args = parser.parse_args(argv)
    drives = [d for d in args.drives.split(',') if d]
    changes = [c for c in args.changes.split(',') if c]
    for change in changes:
        if change != 'as_recorded':
            try:
                change_named(change)
            except KeyError as exc:
                parser.error(f'{exc.args[0]} (or as_recorded)')
    missing = [d for d in drives if not (Path(args.data) / d).exists()]
    if missing:
        parser.error(f'{args.data}: no recording(s) {", ".join(missing)}')
    overrides = parameter_overrides(args.set)
    cases = [(args.data, d, c, args.seed, args.config, overrides) for d in drives for c in changes]
    rows = json.loads(Path(args.from_rows).read_text()) if args.from_rows else run_cases(cases, args.jobs)
    return report(rows, 'kalman % / kalman_forward % distance error', args, parser,
                  {(TABLE_START, TABLE_END): table, (BAR_START, BAR_END): bar_lines})


def report(rows: list[dict], title: str, args: argparse.Namespace, parser: argparse.ArgumentParser,
           blocks: dict[tuple[str, str], Callable[[list[dict]], str]]) -> int:
    """The table, the rows (``--json-rows``), the README blocks (``--readme``) and, last, the JSON summary."""
    print(f'{title} (✗: a speed above twice the truth maximum + 5 m/s)')
    print(table(rows))
    if args.json_rows:
        Path(args.json_rows).write_text(json.dumps(rows, indent=1))
    if args.readme:
        try:
            for (start, end), text in blocks.items():
                fill_block(Path(args.readme), start, end, text(rows))
        except ImuVelocityError as exc:
            parser.error(str(exc))
    print(json.dumps(summary(rows)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
