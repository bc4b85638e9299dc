"""Moving starts (issue 9): every shared car drive as if its logger had been switched on while driving.

    python bench/moving_starts.py [--data ../shared/data] [--fractions 0.2,0.35,...] [--jobs N]
                                  [--config YAML] [--set NAME=VALUE] [--readme README.md]
                                  [--json-rows ROWS.json | --from-rows ROWS.json]

Each drive of the robustness suite is cut at fixed fractions of its span (``start_at_F``: moving there,
or standing) and run from there with ``--initial-speed`` = the truth's first speed there; kitti_0001, which
starts moving as recorded, joins as it is. Prints a table of `kalman` / `kalman_forward` distance errors
and, last, the robustness suite's JSON line (``cases``, ``kalman_median_pct``, ``kalman_max_pct``,
``forward_median_pct``, ``forward_max_pct``, ``diverged``). The rows feed ``bench/loo.py`` like the suite's.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from robustness import CAR_DRIVES, ROOT, parameter_overrides, report, run_cases, table  # noqa: E402

from imu_velocity.perturbations import START_AT  # noqa: E402

FRACTIONS = (0.2, 0.27, 0.35, 0.42, 0.5, 0.57, 0.65, 0.72)
STARTING_MOVING = ('kitti_0001',)
"""shared drives that start moving as recorded, short ones: run as they are"""
TABLE_START = '<!-- moving-starts:start -->'
TABLE_END = '<!-- moving-starts:end -->'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', default=str(ROOT.parent / 'shared' / 'data'))
    parser.add_argument('--fractions', default=','.join(f'{f:g}' for f in FRACTIONS))
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--config', default=None, help='estimator parameter file (velocity_estimator)')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='an estimator parameter over the config (YAML value)')
    parser.add_argument('--json-rows', default=None, help='also write every row to this JSON file')
    parser.add_argument('--readme', default=None, help=f'fill the {TABLE_START} block of this file')
    parser.add_argument('--from-rows', default=None, metavar='ROWS.json', help='run nothing: table and JSON '
                        'from the rows of an earlier --json-rows run')
    args = parser.parse_args(argv)
    try:
        fractions = [float(f) for f in args.fractions.split(',') if f]
    except ValueError:
        parser.error(f'--fractions {args.fractions!r}: expected numbers between 0 and 1, comma-separated')
    if not all(0.0 <= f < 1.0 for f in fractions):
        parser.error(f'--fractions {args.fractions!r}: each must be at least 0 and below 1')
    missing = [d for d in (*CAR_DRIVES, *STARTING_MOVING) if not (Path(args.data) / d).exists()]
    if missing:
        parser.error(f'{args.data}: no recording(s) {", ".join(missing)}')
    overrides = parameter_overrides(args.set)
    cases = [(args.data, d, f'{START_AT}{f:g}', 1, args.config, overrides) for d in CAR_DRIVES for f in fractions]
    cases += [(args.data, d, 'as_recorded', 1, args.config, overrides) for d in STARTING_MOVING]
    rows = json.loads(Path(args.from_rows).read_text()) if args.from_rows else run_cases(cases, args.jobs)
    return report(rows, 'kalman % / kalman_forward % distance error from a start at each fraction of the drive',
                  args, parser, {(TABLE_START, TABLE_END): table})


if __name__ == '__main__':
    sys.exit(main())
