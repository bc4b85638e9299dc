"""Issue 13's bar across simulator seeds: the 16 cases freshly simulated at each seed (100 Hz).

    python bench/simseeds.py [--seeds 1-10,17] [--jobs 2] [--readme README.md]

For every seed: how many cases trapezoidal integration over-estimates and its median |distance error|,
and `kalman`'s median and worst |distance error| (with the worst case). With ``--readme``, the table
goes between ``<!-- simseeds:start -->`` and ``<!-- simseeds:end -->``. The last line printed is JSON:
``{"seeds", "trapezoidal_over_min", "trapezoidal_median_min_pct", "kalman_median_max_pct",
"kalman_max_pct", "seeds_meeting_bar"}``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from imu_velocity.analysis import compare_recording  # noqa: E402
from imu_velocity.cli import fill_block  # noqa: E402
from imu_velocity.config import CompareConfig, EstimatorConfig  # noqa: E402
from imu_velocity.simulator import CASES, simulate  # noqa: E402

TABLE_START = '<!-- simseeds:start -->'
TABLE_END = '<!-- simseeds:end -->'
METHODS = ('trapezoidal', 'kalman')
BAR_OVER, BAR_TRAPEZOIDAL_PCT, BAR_KALMAN_MEDIAN_PCT, BAR_KALMAN_MAX_PCT = 10, 20.0, 3.0, 8.0


def seeds_from(text: str) -> list[int]:
    """'1-5,17' -> [1, 2, 3, 4, 5, 17]."""
    seeds: list[int] = []
    for part in text.split(','):
        first, _, last = part.partition('-')
        seeds.extend(range(int(first), int(last or first) + 1))
    return seeds


def run_case(args: tuple[int, int]) -> tuple[int, int, dict[str, float]]:
    case, seed = args
    series, truth = simulate(case, 100.0, seed)
    result = compare_recording(f'case{case:02d}/seed{seed}', series, truth, CompareConfig(), EstimatorConfig(),
                               methods=METHODS)
    return case, seed, {m: float(result.scores[m].distance_error_pct) for m in METHODS}


def seed_row(seed: int, rows: list[tuple[int, int, dict[str, float]]]) -> dict:
    trapezoidal = [r[2]['trapezoidal'] for r in rows]
    kalman = [abs(r[2]['kalman']) for r in rows]
    worst = max(rows, key=lambda r: abs(r[2]['kalman']))
    row = {'seed': seed, 'trapezoidal_over': sum(e > 0 for e in trapezoidal),
           'trapezoidal_median_pct': statistics.median(abs(e) for e in trapezoidal),
           'kalman_median_pct': statistics.median(kalman), 'kalman_max_pct': max(kalman),
           'worst_case': worst[0], 'worst_pct': worst[2]['kalman']}
    row['meets_bar'] = (row['trapezoidal_over'] >= BAR_OVER and row['trapezoidal_median_pct'] >= BAR_TRAPEZOIDAL_PCT
                        and row['kalman_median_pct'] <= BAR_KALMAN_MEDIAN_PCT
                        and row['kalman_max_pct'] <= BAR_KALMAN_MAX_PCT)
    return row


def table(rows: list[dict]) -> str:
    lines = ['| seed | trapezoidal over-estimates | trapezoidal median |err| % | kalman median |err| % | '
             'kalman worst % (case) | bar |', '|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f"| {r['seed']} | {r['trapezoidal_over']} of {len(CASES)} | {r['trapezoidal_median_pct']:.0f} | "
                     f"{r['kalman_median_pct']:.1f} | {r['worst_pct']:+.1f} ({r['worst_case']}) | "
                     f"{'met' if r['meets_bar'] else '**not met**'} |")
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', default='1-10,17,40', help="seeds, e.g. '1-5,17'")
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--readme', help='README to update between the simseeds markers')
    args = parser.parse_args(argv)
    seeds = seeds_from(args.seeds)
    cases = [(sc.case, seed) for seed in seeds for sc in CASES]
    with ProcessPoolExecutor(max(args.jobs, 1)) as pool:
        results = list(pool.map(run_case, cases))
    rows = [seed_row(seed, [r for r in results if r[1] == seed]) for seed in seeds]
    text = table(rows)
    print(text)
    if args.readme:
        fill_block(Path(args.readme), TABLE_START, TABLE_END, text)
    print(json.dumps({'seeds': len(rows), 'trapezoidal_over_min': min(r['trapezoidal_over'] for r in rows),
                      'trapezoidal_median_min_pct': round(min(r['trapezoidal_median_pct'] for r in rows), 1),
                      'kalman_median_max_pct': round(max(r['kalman_median_pct'] for r in rows), 2),
                      'kalman_max_pct': round(max(r['kalman_max_pct'] for r in rows), 2),
                      'seeds_meeting_bar': sum(r['meets_bar'] for r in rows)}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
