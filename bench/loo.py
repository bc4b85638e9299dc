"""Leave-one-drive-out choice of a setting, from robustness runs (bench/robustness.py --json-rows).

    python bench/loo.py NAME=rows.json[,more.json] [NAME=rows.json ...] [--method kalman|kalman_forward|both]
                        [--readme README.md [--block NAME]]

Each file holds one setting's rows (every drive × change); files joined by commas are one setting's rows
together (the robustness suite's and the moving starts', say). For each drive left out, the setting with the
lowest score on the *other* drives is chosen, and the left-out drive's score under that choice is
reported beside its in-sample score (under the setting chosen on all drives). A drive's score is the
median |distance error| over its cases; a diverged case counts as 100 % (``both``: the mean of the two
filters' scores, the smoothed result and the live odometry weighed alike). A divergence anywhere breaks a
bar outright, and so does a smoothed (``kalman``) case past the perturbation bar's maximum (10 %), which a
median hides: a setting with fewer diverged cases on the drives it is chosen on always wins, then one with
fewer cases past that maximum, and the scores decide between settings with as many. A setting that wins
in-sample but loses left-out is a fit, not a fix. The last line is JSON: ``chosen``, ``left_out_mean_pct``,
``in_sample_mean_pct``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from imu_velocity.cli import fill_block  # noqa: E402

TABLE_START = '<!-- loo:start -->'
TABLE_END = '<!-- loo:end -->'
PERTURBATION_MAX_PCT = 10.0
"""issue 9's bar: ``kalman`` within this on every perturbed case"""


class DriveScore(float):
    """A drive's score (%), carrying how many of its cases diverged and how many missed the bar."""

    diverged: int = 0
    past_bar: int = 0
    """cases whose smoothed (``kalman``) error is past :data:`PERTURBATION_MAX_PCT`"""

    @classmethod
    def of(cls, value: float, diverged: int, past_bar: int) -> DriveScore:
        score = cls(value)
        score.diverged = diverged
        score.past_bar = past_bar
        return score


def drive_scores(rows: list[dict], method: str) -> dict[str, DriveScore]:
    if method == 'both':
        smoothed, forward = drive_scores(rows, 'kalman'), drive_scores(rows, 'kalman_forward')
        return {d: DriveScore.of(0.5 * (smoothed[d] + forward[d]), smoothed[d].diverged, smoothed[d].past_bar)
                for d in smoothed}
    by: dict[str, list[float]] = {}
    diverged: dict[str, int] = {}
    past_bar: dict[str, int] = {}
    for r in rows:
        value = r[method]
        error = 100.0 if value is None or r['diverged'] else abs(value)
        by.setdefault(r['drive'], []).append(min(error, 100.0))
        diverged[r['drive']] = diverged.get(r['drive'], 0) + int(bool(r['diverged']))
        smoothed = r['kalman']
        past = smoothed is None or abs(smoothed) > PERTURBATION_MAX_PCT
        past_bar[r['drive']] = past_bar.get(r['drive'], 0) + int(past)
    return {d: DriveScore.of(statistics.median(v), diverged[d], past_bar[d]) for d, v in by.items()}


def score(scores: dict[str, DriveScore], drives: list[str]) -> float:
    return statistics.mean(scores[d] for d in drives)


def rank(scores: dict[str, DriveScore], drives: list[str]) -> tuple[int, int, float]:
    """What a choice minimises: diverged cases first, then cases past the bar's maximum, then the mean score."""
    return (sum(scores[d].diverged for d in drives), sum(scores[d].past_bar for d in drives),
            score(scores, drives))


def _cell(value: DriveScore) -> str:
    return f'{value:.1f}' + (' ✗' * min(value.diverged, 1)) + (' †' * min(value.past_bar, 1))


def loo_table(settings: dict[str, dict[str, float]]) -> tuple[str, dict]:
    """The markdown table (one row per left-out drive, every setting's score beside it) and the summary."""
    drives = sorted(set.intersection(*(set(s) for s in settings.values())))
    best_all = min(settings, key=lambda n: rank(settings[n], drives))
    names = list(settings)
    lines = ['| left out | chosen on the others | left-out score % | in-sample score % (' + best_all + ') | '
             + ' | '.join(names) + ' |', '|---|---|---|---|' + '---|' * len(names)]
    left_out = []
    for drive in drives:
        others = [d for d in drives if d != drive]
        chosen = min(settings, key=lambda n: rank(settings[n], others))
        left_out.append(settings[chosen][drive])
        cells = ' | '.join(_cell(settings[n][drive]) for n in names)
        lines.append(f'| {drive} | {chosen} | {_cell(settings[chosen][drive])} | {_cell(settings[best_all][drive])} | '
                     f'{cells} |')
    means = ' | '.join(f'{score(settings[n], drives):.1f}' for n in names)
    lines.append(f'| mean | | {statistics.mean(left_out):.1f} | {score(settings[best_all], drives):.1f} | {means} |')
    summary = {'chosen': best_all, 'left_out_mean_pct': round(statistics.mean(left_out), 2),
               'in_sample_mean_pct': round(score(settings[best_all], drives), 2)}
    lines.append('')
    lines.append('✗: a case of that drive diverged (a speed above twice the truth maximum + 5 m/s); †: a case '
                 f'of that drive past {PERTURBATION_MAX_PCT:g} % (`kalman`).')
    return '\n'.join(lines), summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('runs', nargs='+', metavar='NAME=ROWS.json[,ROWS.json]')
    parser.add_argument('--method', default='both', choices=('kalman', 'kalman_forward', 'both'))
    parser.add_argument('--readme', default=None, help=f'fill the {TABLE_START} block of this file')
    parser.add_argument('--block', default=None, help='fill <!-- loo:NAME:start --> instead (one block per setting)')
    args = parser.parse_args(argv)
    settings: dict[str, dict[str, float]] = {}
    for item in args.runs:
        name, _, paths = item.rpartition('=')
        rows = [row for path in paths.split(',') for row in json.loads(Path(path).read_text())]
        settings[name] = drive_scores(rows, args.method)
    text, summary = loo_table(settings)
    print(text)
    if args.readme:
        start, end = (TABLE_START, TABLE_END) if args.block is None else (f'<!-- loo:{args.block}:start -->',
                                                                        f'<!-- loo:{args.block}:end -->')
        fill_block(Path(args.readme), start, end,
                   f'Scored on `{args.method}`; chosen: **{summary["chosen"]}**.\n\n{text}')
    print(json.dumps(summary))
    return 0


if __name__ == '__main__':
    sys.exit(main())
