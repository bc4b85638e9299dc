"""Offline speed (issue 10): reading, the filter, the thesis filter and whole compare runs, measured in one run.

    python bench/offline.py [--data ../shared/data] [--drive rtklib_drive0708] [--repeat 5] [--no-hour]

On one real drive, in the same run: ``imu-velocity compare DRIVE --no-figures`` as a subprocess
(process start included, best of ``--repeat``: ``compare_samples_per_s``, and its ``peak_rss_mb``) and, each
in turn after one of those, reading the IMU topic with plain rosbags, one deserialised message at a time
(``rosbags_samples_per_s``, best of as many; ``compare_vs_rosbags_read``), and with the
package's columnar reader (``read_samples_per_s``); the strapdown filter per sample over the whole drive,
batched as ``compare`` runs it (``StrapdownEstimator.run``, ``filter_step_us``) and one ``update`` call at a
time as the node does (``filter_update_us``); the thesis per-axis filter compiled against filterpy
(``thesis_kf_vs_filterpy``, ``thesis_kf_max_abs_diff``); two drives compared with ``--jobs 2`` against
``--jobs 1`` (``jobs_speedup``). The filter's first :data:`REFERENCE_SAMPLES` run compiled and as their
uncompiled reference (``NUMBA_DISABLE_JIT=1``, ``filter_step_reference_us``), each in a process of its own:
every estimate and the final state and covariance compared (``filter_max_abs_diff``);
``filter_compile_s`` / ``filter_cached_start_s``: a fresh process's :func:`warm_up` with an empty and with a
filled numba cache. Then the 1-hour 1 kHz simulated drive (:func:`hour_drive`, written once under
``out/bench``): one ``compare --no-figures`` of it, its wall time and its own peak RSS against its decoded
t, accel and gyro arrays (``hour_*``; issue 10's memory bar: ``hour_rss_vs_arrays`` ≤ 3). Last line: JSON
with issue 10's fields and these.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from imu_velocity import bagio  # noqa: E402
from imu_velocity.bagio import read_recording_imu  # noqa: E402
from imu_velocity.cli import fill_block  # noqa: E402
from imu_velocity.kalman import ThesisKalmanConfig, filter_axes, filter_axes_reference  # noqa: E402
from imu_velocity.strapdown import StrapdownEstimator  # noqa: E402
from imu_velocity.warm_up import warm_up  # noqa: E402

CLI = Path(sys.executable).with_name('imu-velocity')
HOUR_S = 3600.0
HOUR_BAG = ROOT / 'out' / 'bench' / 'hour_1khz'
"""where the 1-hour 1 kHz drive is kept between runs (written on the first, ~3 minutes)"""
JOBS_DRIVES = ('wid_trial02', 'wid_trial03')
REFERENCE_SAMPLES = 6000
"""samples the uncompiled reference runs (a minute of driving at 100 Hz: it runs at about a millisecond a sample)"""
README_START = '<!-- offline-bench:start -->'
README_END = '<!-- offline-bench:end -->'
TARGETS = {'compare_samples_per_s': '>= 100,000', 'compare_vs_rosbags_read': '<= 3', 'filter_step_us': '<= 5',
           'filter_max_abs_diff': '<= 1e-9', 'thesis_kf_vs_filterpy': '>= 50', 'thesis_kf_max_abs_diff': '<= 1e-9',
           'hour_rss_vs_arrays': '<= 3'}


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


def hour_drive(path: Path) -> Path:
    """The 1-hour 1 kHz drive, written once and kept: the urban case (17) simulated at 1 kHz, tiled to an hour
    (each tile starts and ends standing), with its truth at 10 Hz."""
    if (path / 'metadata.yaml').exists():
        return path
    from imu_velocity.bagwriter import write_bag
    from imu_velocity.simulator import simulate
    from imu_velocity.types import GroundTruth

    imu, truth = simulate(17, 1000.0, 1)
    span = float(imu.t[-1] - imu.t[0]) + 1e-3
    tiles = int(np.ceil(HOUR_S / span))
    step = max(1, int(round(0.1 / float(np.median(np.diff(truth.t))))))

    def tiled(t: np.ndarray, *columns: np.ndarray) -> tuple[np.ndarray, ...]:
        """the stamps, each tile a span later, and the columns repeated, cut at the hour"""
        stamps = np.concatenate([t + k * span for k in range(tiles)])
        keep = stamps < imu.t[0] + HOUR_S
        return (stamps[keep], *(np.concatenate([c] * tiles)[keep] for c in columns))

    t, accel, gyro = tiled(imu.t, imu.accel, imu.gyro)
    drive = replace(imu, t=t, accel=accel, gyro=gyro, stamp_ns=None)
    reference = GroundTruth(*tiled(truth.t[::step], truth.xy[::step], truth.speed[::step], truth.yaw[::step]))
    staging = path.with_name(f'.{path.name}.partial')
    shutil.rmtree(staging, ignore_errors=True)
    write_bag(staging / path.name, drive, reference)
    (staging / path.name).rename(path)
    staging.rmdir()
    return path


def hour_run(bag: Path) -> tuple[int, float, float, float]:
    """(samples, decoded array MB, compare's wall s, its own peak RSS MB) of the hour drive. The decoded arrays
    are what the reader gives: t, accel and gyro as float64, 7 doubles a sample of the ones compare scored."""
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        proc = subprocess.Popen([str(CLI), 'compare', str(bag), '--out', out, '--no-figures'],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        code = os.waitstatus_to_exitcode(status)
        if code != 0:
            raise RuntimeError(f'{bag}: compare exited with {code}')
        n = json.loads((Path(out) / 'summary.json').read_text())['bags'][0]['samples']
    return n, n * 7 * 8 / 1e6, wall, usage.ru_maxrss / 1024.0


def compare_run(bags: list[Path], jobs: int) -> float:
    """Wall time of one ``imu-velocity compare --no-figures`` process."""
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([str(CLI), 'compare', *map(str, bags), '--out', out, '--no-figures', '--jobs', str(jobs)],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return time.perf_counter() - start


def filter_run(series) -> tuple[float, float]:
    """Seconds per sample of the filter over the whole drive: batched (:meth:`StrapdownEstimator.run`, what
    ``compare`` runs, best of three) and one :meth:`StrapdownEstimator.update` call at a time (what the node
    runs)."""
    t, accel, gyro = series.t, series.accel, series.gyro
    batch_s, _ = best_of(3, lambda: StrapdownEstimator().run(t, accel, gyro))
    est = StrapdownEstimator()
    start = time.perf_counter()
    for i in range(len(t)):
        est.update(t[i], accel[i], gyro[i])
    return batch_s / len(t), (time.perf_counter() - start) / len(t)


REFERENCE_CODE = """
import sys, time, numpy as np
from pathlib import Path
from imu_velocity.bagio import read_recording_imu
from imu_velocity.strapdown import StrapdownEstimator
series = read_recording_imu(Path(sys.argv[1]))
n = int(sys.argv[2])
est = StrapdownEstimator()
start = time.perf_counter()
rows = est.run(series.t[:n], series.accel[:n], series.gyro[:n])
elapsed = (time.perf_counter() - start) / n
np.save(sys.argv[3], np.concatenate([rows.ravel(), est.P.ravel(), est.v, est.p]))
print(elapsed)
"""


def reference_run(bag: Path, samples: int, uncompiled: bool) -> tuple[float, np.ndarray]:
    """The filter over the first ``samples`` of the drive in a process of its own, compiled or (``NUMBA_DISABLE_JIT``)
    as its uncompiled reference: seconds per sample, and every estimate with the final state and covariance."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'states.npy'
        env = {**os.environ, 'PYTHONPATH': str(ROOT), **({'NUMBA_DISABLE_JIT': '1'} if uncompiled else {})}
        run = subprocess.run([sys.executable, '-c', REFERENCE_CODE, str(bag), str(samples), str(out)], check=True,
                             capture_output=True, text=True, env=env)
        return float(run.stdout.split()[-1]), np.load(out)


def kernel_start_s(cache_dir: str) -> float:
    """Wall time of a fresh process's first call of the strapdown kernels (import excluded), with numba's
    cache in ``cache_dir``: an empty one compiles, a filled one loads."""
    code = ('import time; from imu_velocity import warm_up as k; s = time.perf_counter(); k.warm_up(); '
            'print(time.perf_counter() - s)')
    env = {**os.environ, 'NUMBA_CACHE_DIR': cache_dir, 'PYTHONPATH': str(ROOT)}
    out = subprocess.run([sys.executable, '-c', code], check=True, capture_output=True, text=True, env=env)
    return float(out.stdout.split()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', default=str(ROOT.parent / 'shared' / 'data'))
    parser.add_argument('--drive', default='rtklib_drive0708')
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--readme', help='fill the offline-bench block of this README with the figures')
    parser.add_argument('--no-hour', action='store_true', help='leave out the 1-hour 1 kHz drive')
    args = parser.parse_args(argv)
    data = Path(args.data)
    bag = data / args.drive
    # compare and the rosbags read taken in turns, so that both see the machine as it is (shared, noisy)
    compare_times, rosbags_times = [], []
    for _ in range(args.repeat):
        compare_times.append(compare_run([bag], 1))
        read, objects = best_of(1, lambda: bagio._read_imu_objects(bag, None))
        rosbags_times.append(read)
    compare_s, rosbags_s = min(compare_times), min(rosbags_times)
    peak_rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    read_s, series = best_of(args.repeat, lambda: read_recording_imu(bag))
    n = len(series)
    assert len(objects.stamp) == n
    warm_up()
    step_s, update_s = filter_run(series)
    _, states = reference_run(bag, REFERENCE_SAMPLES, uncompiled=False)
    reference_step_s, reference_states = reference_run(bag, REFERENCE_SAMPLES, uncompiled=True)
    filter_diff = float(np.nanmax(np.abs(states - reference_states)))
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
    hour = None if args.no_hour else hour_run(hour_drive(HOUR_BAG))
    print(f'{args.drive}: {n} samples; compare {compare_s:.1f} s ({n / compare_s:.0f} samples/s, peak RSS '
          f'{peak_rss_mb:.0f} MB), {compare_s / rosbags_s:.1f}x reading it with rosbags ({rosbags_s:.2f} s); '
          f'columnar read {read_s:.3f} s; strapdown step {step_s * 1e6:.1f} us batched, {update_s * 1e6:.0f} us a '
          f'call (uncompiled {reference_step_s * 1e6:.0f} us, max |difference| {filter_diff:.2e}; first start '
          f'{first_start_s:.2f} s, cached {cached_start_s:.2f} s)')
    print(f'thesis filter, 2 axes: compiled {fast_s * 1e3:.1f} ms, filterpy {ref_s:.2f} s ({ref_s / fast_s:.0f}x), '
          f'max |difference| {diff:.2e}; first call {compile_s:.2f} s')
    print(f'{" + ".join(JOBS_DRIVES)}: --jobs 2 is {jobs_speedup:.2f}x --jobs 1')
    if hour is not None:
        print(f'the hour at 1 kHz: {hour[0]} samples ({hour[1]:.0f} MB of t, accel, gyro); compare {hour[2]:.0f} s, '
              f'peak RSS {hour[3]:.0f} MB ({hour[3] / hour[1]:.1f}x the arrays)')
    figures = {'samples': n, 'compare_samples_per_s': round(n / compare_s, 1),
               'rosbags_samples_per_s': round(n / rosbags_s, 1), 'read_samples_per_s': round(n / read_s, 1),
               'filter_step_us': round(step_s * 1e6, 2), 'filter_update_us': round(update_s * 1e6, 2),
               'filter_step_reference_us': round(reference_step_s * 1e6, 2),
               'filter_max_abs_diff': filter_diff, 'filter_compile_s': round(first_start_s, 3),
               'filter_cached_start_s': round(cached_start_s, 3), 'thesis_kf_vs_filterpy': round(ref_s / fast_s, 1),
               'thesis_kf_max_abs_diff': diff, 'thesis_kf_compile_s': round(compile_s, 3),
               'peak_rss_mb': round(peak_rss_mb, 1), 'jobs_speedup': round(jobs_speedup, 2),
               'compare_vs_rosbags_read': round(compare_s / rosbags_s, 2)}
    if hour is not None:
        figures.update({'hour_samples': hour[0], 'hour_arrays_mb': round(hour[1], 1),
                        'hour_compare_s': round(hour[2], 1), 'hour_peak_rss_mb': round(hour[3], 1),
                        'hour_rss_vs_arrays': round(hour[3] / hour[1], 2)})
    if args.readme:
        fill_block(Path(args.readme), README_START, README_END, readme_table(figures, args.drive))
    print(json.dumps(figures))
    return 0


if __name__ == '__main__':
    sys.exit(main())
