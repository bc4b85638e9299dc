"""Writes a comparison: table, ``summary.json``, per-sample CSV, figures and ``report.md``.

Every file is written under a temporary name and renamed when complete.
``summary.json`` is written last and only when every recording succeeded;
otherwise the finished recordings go to ``summary.incomplete.json``.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import os
import shutil
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import BagResult

__all__ = ['format_table', 'recording_folder', 'write_bag_outputs', 'write_report', 'write_summary']

METHOD_STYLE = {
    'trapezoidal': ('tab:blue', 'trapezoidal'),
    'triangles': ('tab:orange', 'repeated triangles'),
    'triangles_pchip': ('tab:olive', 'triangles (pchip variant)'),
    'kalman_thesis': ('tab:purple', 'Kalman (thesis, per axis)'),
    'kalman': ('tab:red', 'Kalman (strapdown EKF smoothed stop by stop: forward + time-reversed pass)'),
    'kalman_forward': ('tab:brown', 'Kalman forward only (causal: the estimator node\'s odom)'),
    'kalman_live': ('tab:pink', 'Kalman as the estimator node smoothed it live (smoothed/path)'),
    'kalman_forward_live': ('tab:olive', 'Kalman as the estimator node published it on odom'),
}


@contextmanager
def _written(path: Path, tmp_name: str) -> Iterator[Path]:
    """Write to ``tmp_name`` beside ``path`` and rename it into place when whole; an interruption
    (Ctrl-C included) leaves neither a half file nor the temporary one."""
    tmp = path.with_name(tmp_name)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _atomic_write_text(path: Path, text: str) -> None:
    with _written(path, path.name + '.partial') as tmp:
        tmp.write_text(text)


def recording_folder(name: str) -> str:
    """The folder name of one recording's outputs under the report folder."""
    return ''.join(ch if ch.isalnum() or ch in '-_' else '_' for ch in Path(name).name.removesuffix('.mcap'))


def _fmt(value: float | None, digits: int = 1) -> str:
    return '—' if value is None else f'{value:.{digits}f}'


def format_table(result: BagResult) -> str:
    truth = result.truth
    head = (f'{result.bag}: {len(result.series)} samples, {result.series.duration:.1f} s'
            + (f', truth distance {truth.distance:.1f} m' if truth is not None else ', no truth'))
    rows = [f'{"method":<16} {"distance m":>11} {"dist err %":>10} {"end err m":>10} {"RMSE m":>9} {"v end m/s":>9}']
    for name, s in result.scores.items():
        rows.append(f'{name:<16} {s.distance_m:>11.1f} {_fmt(s.distance_error_pct, 2):>10} '
                    f'{_fmt(s.end_error_m):>10} {_fmt(s.path_rmse_m):>9} {s.final_speed_mps:>9.2f}')
    return '\n'.join([head, *rows])


@functools.cache
def _pyplot():
    """matplotlib, imported only when a figure is drawn (``compare --no-figures`` never pays for it)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _figure_signals(result: BagResult, path: Path) -> None:
    plt = _pyplot()
    s = result.series
    t = s.t - s.t[0]
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    thesis = result.paths.get('kalman_thesis')
    for k, label in enumerate(('ground x (forward at start)', 'ground y')):
        ax = axes[k]
        if thesis is not None:
            ax.plot(t, thesis.extras['accel_ground_raw'][:, k], lw=0.4, color='0.6', label='raw')
            ax.plot(t, thesis.accel_filtered[:, k], lw=0.8, color='tab:purple', label='Kalman filtered (thesis)')
        ax.set_ylabel(f'accel {label}\nm/s²')
        ax.legend(loc='upper right', fontsize=8)
    ax = axes[2]
    ax.plot(t, s.gyro[:, 2], lw=0.4, color='0.6', label='raw gyro z')
    ekf = result.paths.get('kalman')
    if ekf is not None and ekf.t.size > 2:
        rate = np.gradient(np.unwrap(ekf.heading), ekf.t)
        ax.plot(ekf.t - s.t[0], rate, lw=0.8, color='tab:red', label='EKF heading rate')
    ax.set_ylabel('yaw rate\nrad/s')
    ax.set_xlabel('time s')
    ax.legend(loc='upper right', fontsize=8)
    fig.suptitle(f'{result.bag}: raw and filtered signals')
    fig.tight_layout()
    _save(fig, path)


def _figure_path(result: BagResult, path: Path) -> None:
    fig, ax = _pyplot().subplots(figsize=(8, 8))
    truth = result.truth
    if truth is not None and truth.has_path:
        txy = truth.xy - truth.xy[0]
        ax.plot(txy[:, 0], txy[:, 1], color='black', lw=2.0, label='ground truth')
    for name, p in result.paths.items():
        color, label = METHOD_STYLE.get(name, (None, name))
        xy = p.extras.get('xy_aligned', p.xy)
        ax.plot(xy[:, 0], xy[:, 1], lw=1.0, color=color, label=label)
    ax.set_aspect('equal', adjustable='datalim')
    _finish(fig, ax, 'x m', 'y m', f'{result.bag}: 2-D path of each method', path)


def _figure_speed(result: BagResult, path: Path) -> None:
    fig, ax = _pyplot().subplots(figsize=(10, 4))
    t0 = result.series.t[0]
    truth = result.truth
    if truth is not None and truth.speed is not None and truth.has_path:
        ax.plot(truth.t - t0, truth.speed, color='black', lw=2.0, label='ground truth')
    for name, p in result.paths.items():
        color, label = METHOD_STYLE.get(name, (None, name))
        ax.plot(p.t - t0, p.speed, lw=0.8, color=color, label=label)
    _finish(fig, ax, 'time s', 'speed m/s', f'{result.bag}: speed', path)


def _finish(fig, ax, xlabel: str, ylabel: str, title: str, path: Path) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    _save(fig, path)


def _save(fig, path: Path) -> None:
    try:
        with _written(path, path.stem + '.partial.png') as tmp:
            fig.savefig(tmp, dpi=90)
    finally:
        _pyplot().close(fig)


def _write_samples(result: BagResult, path: Path) -> None:
    s = result.series
    names = list(result.paths)
    header = ['t', 'ax', 'ay', 'az', 'gx', 'gy', 'gz']
    columns = [s.t - s.t[0], *s.accel.T, *s.gyro.T]
    for name in names:
        p = result.paths[name]
        xy = p.extras.get('xy_aligned', p.xy)
        for label, values in (('x', xy[:, 0]), ('y', xy[:, 1]), ('speed', p.speed), ('heading', p.heading)):
            header.append(f'{name}_{label}')
            columns.append(np.interp(s.t, p.t, values) if p.t.size != s.t.size else values)
    with _written(path, path.name + '.partial') as tmp, tmp.open('w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(np.column_stack(columns).round(6).tolist())


def write_bag_outputs(result: BagResult, out: Path) -> dict[str, str]:
    """Figures and CSV of one recording; returns their paths relative to ``out``."""
    slug = recording_folder(result.bag)
    folder = out / slug
    # written beside it first and moved in when all are done: an interrupted run leaves no part of them
    staging = out / f'.{slug}.partial'
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    names = {'signals': 'signals.png', 'path': 'path.png', 'speed': 'speed.png', 'samples': 'samples.csv'}
    try:
        _figure_signals(result, staging / names['signals'])
        _figure_path(result, staging / names['path'])
        _figure_speed(result, staging / names['speed'])
        _write_samples(result, staging / names['samples'])
        folder.mkdir(parents=True, exist_ok=True)
        for name in names.values():
            os.replace(staging / name, folder / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return {k: str((folder / name).relative_to(out)) for k, name in names.items()}


def write_summary(results: Sequence[BagResult], out: Path, complete: bool,
                  failed: Sequence[tuple[str, str]] = (), not_done: Sequence[str] = ()) -> Path:
    """``summary.json`` when every recording was compared; else ``summary.incomplete.json`` with the
    finished ones, each failed recording and its error, and those an interruption left undone."""
    content: dict[str, Any] = {'bags': [r.summary() for r in results]}
    if not complete:
        content['failed'] = [{'bag': name, 'error': error} for name, error in failed]
        content['not_done'] = list(not_done)
    payload = _strict_json(content)
    target = out / ('summary.json' if complete else 'summary.incomplete.json')
    _atomic_write_text(target, json.dumps(payload, indent=2, allow_nan=False) + '\n')
    if complete:
        (out / 'summary.incomplete.json').unlink(missing_ok=True)
    return target


def _strict_json(value: Any) -> Any:
    """``value`` with every non-finite float as null: bare NaN / Infinity tokens are not JSON, and
    strict parsers (browsers, jq, most languages) refuse the whole file."""
    if isinstance(value, dict):
        return {k: _strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict_json(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_report(results: Sequence[BagResult], files: dict[str, dict[str, str]], out: Path,
                 errors: Sequence[str] = ()) -> Path:
    lines = ['# imu_velocity comparison', '',
             'Methods: trapezoidal (cumtrapz), repeated triangles (thesis IntTriang), the pchip variant of the',
             'triangles, the thesis per-axis Kalman filter, the strapdown EKF smoothed stop by stop by a second,',
             'time-reversed pass (`kalman`, the velocity_estimator node\'s smoothed/path) and the same EKF forward',
             'only (`kalman_forward`: causal, the node\'s odom). Paths are rotated about their start so their direction after the first',
             'metres matches the truth (IMU-only odometry has no absolute heading).', '']
    if errors:
        lines += ['## Failed recordings', '', *[f'- {e}' for e in errors], '']
    for r in results:
        f = files.get(r.bag, {})
        lines += [f'## {r.bag}', '', '```', format_table(r), '```', '']
        if r.counters:
            shown = ', '.join(f'{k} {v:.3g}' if isinstance(v, float) else f'{k} {v}' for k, v in r.counters.items()
                              if v)
            lines += [f'Estimator counters: {shown}', '']
        for key, title in (('path', '2-D path'), ('speed', 'speed'), ('signals', 'raw vs filtered signals')):
            if key in f:
                lines += [f'![{title}]({f[key]})', '']
        if 'samples' in f:
            lines += [f'Per-sample values: [{f["samples"]}]({f["samples"]})', '']
    target = out / 'report.md'
    _atomic_write_text(target, '\n'.join(lines) + '\n')
    return target
