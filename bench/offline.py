"""Offline speed (issue 10): reading, the filter, the thesis filter and whole compare runs, measured in one run.

    python bench/offline.py [--data ../shared/data] [--drive rtklib_drive0708] [--repeat 3]

On one real drive, in the same run: ``imu-velocity compare DRIVE --no-figures`` as a subprocess
(process start included: ``compare_samples_per_s``, and its ``peak_rss_mb``); reading the IMU topic
with plain rosbags, one deserialised message at a time (``rosbags_samples_per_s``) and with the
package's columnar reader (``read_samples_per_s``); one strapdown EKF step
(``StrapdownEstimator.update``, ``filter_step_us``); the thesis per-axis filter compiled against
filterpy (``thesis_kf_vs_filterpy``, ``thesis_kf_max_abs_diff``); two drives compared with ``--jobs 2``
against ``--jobs 1`` (``jobs_speedup``). The strapdown step runs compiled (``filter_step_us``) and as its
uncompiled reference (``filter_step_reference_us``) over the whole drive, their state and covariance
compared every 100 samples (``filter_max_abs_diff``); ``filter_compile_s`` / ``filter_cached_start_s``:
a fresh process's first kernel call with an empty and with a filled numba cache. Last line: JSON with
issue 10's fields. The one-hour 1 kHz drive is not run (3.6 M samples, three passes: about 20 minutes at
today's step).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from imu_velocity import bagio  # noqa: E402
from imu_velocity.bagio import read_recording_imu  # noqa: E402
from imu_velocity.cli import fill_block  # noqa: E402
from imu_velocity.kalman import ThesisKalmanConfig, filter_axes, filter_axes_reference  # noqa: E402
from imu_velocity.strapdown import StrapdownEstimator  # noqa: E402
from imu_velocity.strapdown import warm_up  # noqa: E402

CLI = Path(sys.executable).with_name('imu-velocity')
JOBS_DRIVES = ('wid_trial02', 'wid_trial03')
README_START = '<!-- offline-bench:start -->'
README_END = '<!-- offline-bench:end -->'
TARGETS = {'compare_samples_per_s': '>= 100,000', 'compare_vs_rosbags_read': '<= 3', 'filter_step_us': '<= 5',
           'filter_max_abs_diff': '<= 1e-9', 'thesis_kf_vs_filterpy': '>= 50', 'thesis_kf_max_abs_diff': '<= 1e-9'}


def readme_table(figures: dict, drive: str) -> str:
    """The README's table of one run's figures, with issue 10's targets beside them."""
    lines = [f'`make bench` on {drive} ({figures["samples"]} samples), one run:', '',
             '| figure | value | target |', '|---|---|---|']
    for key, value in figures.items():
        shown = 'n/a' if value is None else (f'{value:.3g}' if isinstance(value, float) else value)
        lines.append(f'| `{key}` | {shown} | {TARGETS.get(key, "")} |')
    return '\n'.join(lines)


def best_of(repeat: int, run) -> tuple[float, np.ndarray]:
    best, out = float('inf'), None
    for _ in range(repeat):
        start = time.perf_counter()
        out = run()
        best = min(best, time.perf_counter() - start)
    return best, out


def compare_run(bags: list[Path], jobs: int) -> float:
    """Wall time of one ``imu-velocity compare --no-figures`` process."""
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([str(CLI), 'compare', *map(str, bags), '--out', out, '--no-figures', '--jobs', str(jobs)],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return time.perf_counter() - start


def filter_run(series, compiled: bool) -> tuple[float, np.ndarray]:
    """Seconds per sample of :meth:`StrapdownEstimator.update` over the whole drive, and its state and
    covariance every 100 samples."""
    est = StrapdownEstimator(compiled=compiled)
    t, accel, gyro = series.t, series.accel, series.gyro
    states = []
    elapsed = 0.0
    for i in range(len(t)):
        start = time.perf_counter()
        est.update(t[i], accel[i], gyro[i])
        elapsed += time.perf_counter() - start
        if i % 100 == 0 or i == len(t) - 1:
            states.append(np.concatenate([est.p, est.v, est.R.ravel(), est.ba, est.bg, est.P.ravel()]))
    return elapsed / len(t), np.array(states)


def kernel_start_s(cache_dir: str) -> float:
    """Wall time of a fresh process's first call of the strapdown kernels (import excluded), with numba's
    cache in ``cache_dir``: an empty one compiles, a filled one loads."""
    code = ('import time; from imu_velocity import strapdown as k; s = time.perf_counter(); k.warm_up(); '
            'print(time.perf_counter() - s)')
    env = {**os.environ, 'NUMBA_CACHE_DIR': cache_dir, 'PYTHONPATH': str(ROOT)}
    out = subprocess.run([sys.executable, '-c', code], check=True, capture_output=True, text=True, env=env)
    return float(out.stdout.split()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', default=str(ROOT.parent / 'shared' / 'data'))
    parser.add_argument('--drive', default='rtklib_drive0708')
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--readme', help='fill the offline-bench block of this README with the figures')
    args = parser.parse_args(argv)
    data = Path(args.data)
    bag = data / args.drive
    compare_s = compare_run([bag], 1)
    peak_rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    rosbags_s, objects = best_of(args.repeat, lambda: bagio._read_imu_objects(bag, None))
    read_s, series = best_of(args.repeat, lambda: read_recording_imu(bag))
    n = len(series)
    assert len(objects.stamp) == n
    warm_up()
    step_s, states = filter_run(series, True)
    reference_step_s, reference_states = filter_run(series, False)
    filter_diff = float(np.max(np.abs(states - reference_states)))
    with tempfile.TemporaryDirectory() as cache:
        first_start_s, cached_start_s = kernel_start_s(cache), kernel_start_s(cache)
    t, accel = series.t, series.accel[:, :2]
    cfg = ThesisKalmanConfig()
    start = time.perf_counter()
    filter_axes(t[:3], accel[:3], cfg)
    compile_s = time.perf_counter() - start
    fast_s, fast = best_of(args.repeat, lambda: filter_axes(t, accel, cfg))
    ref_s, ref = best_of(1, lambda: filter_axes_reference(t, accel, cfg))
    diff = float(np.max(np.abs(fast - ref)))
    pair = [data / d for d in JOBS_DRIVES]
    jobs_speedup = compare_run(pair, 1) / compare_run(pair, 2)
    print(f'{args.drive}: {n} samples; compare {compare_s:.1f} s ({n / compare_s:.0f} samples/s, peak RSS '
          f'{peak_rss_mb:.0f} MB), {compare_s / rosbags_s:.1f}x reading it with rosbags ({rosbags_s:.2f} s); '
          f'columnar read {read_s:.3f} s; strapdown step {step_s * 1e6:.0f} us (uncompiled '
          f'{reference_step_s * 1e6:.0f} us, max |difference| {filter_diff:.2e}; kernels first start '
          f'{first_start_s:.2f} s, cached {cached_start_s:.2f} s)')
    print(f'thesis filter, 2 axes: compiled {fast_s * 1e3:.1f} ms, filterpy {ref_s:.2f} s ({ref_s / fast_s:.0f}x), '
          f'max |difference| {diff:.2e}; first call {compile_s:.2f} s')
    print(f'{" + ".join(JOBS_DRIVES)}: --jobs 2 is {jobs_speedup:.2f}x --jobs 1')
    figures = {'samples': n, 'compare_samples_per_s': round(n / compare_s, 1),
               'rosbags_samples_per_s': round(n / rosbags_s, 1), 'read_samples_per_s': round(n / read_s, 1),
               'filter_step_us': round(step_s * 1e6, 2), 'filter_step_reference_us': round(reference_step_s * 1e6, 2),
               'filter_max_abs_diff': filter_diff, 'filter_compile_s': round(first_start_s, 3),
               'filter_cached_start_s': round(cached_start_s, 3), 'thesis_kf_vs_filterpy': round(ref_s / fast_s, 1),
               'thesis_kf_max_abs_diff': diff, 'thesis_kf_compile_s': round(compile_s, 3),
               'peak_rss_mb': round(peak_rss_mb, 1), 'jobs_speedup': round(jobs_speedup, 2),
               'compare_vs_rosbags_read': round(compare_s / rosbags_s, 2)}
    if args.readme:
        fill_block(Path(args.readme), README_START, README_END, readme_table(figures, args.drive))
    print(json.dumps(figures))
    return 0


if __name__ == '__main__':
    sys.exit(main())
