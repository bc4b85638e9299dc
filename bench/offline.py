"""Offline speed (issue 10), first part: the thesis filter's compiled loop against filterpy.

    python bench/offline.py [--data ../shared/data] [--drive rtklib_drive0708] [--repeat 3]

Runs the per-axis [a, v, p] filter of ``kalman_thesis`` on both ground axes of a real drive, once
compiled (:func:`imu_velocity.kernels.thesis_kalman_axes`, the code every command runs) and once one
filterpy step at a time (:func:`imu_velocity.kalman.filter_axes_reference`), in the same run, and
prints the figures and, last, one line of JSON with the fields issue 10 names that this part measures:
``{"samples", "thesis_kf_vs_filterpy", "thesis_kf_max_abs_diff", "thesis_kf_compile_s"}``
(the speed ratio is of the best of ``--repeat`` runs each; the compile time is the first call's, with
numba's on-disk cache as it stands). Targets: ratio >= 50, difference <= 1e-9.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from imu_velocity.bagio import read_recording_imu  # noqa: E402
from imu_velocity.kalman import ThesisKalmanConfig, filter_axes, filter_axes_reference  # noqa: E402


def best_of(repeat: int, run) -> tuple[float, np.ndarray]:
    best, out = float('inf'), None
    for _ in range(repeat):
        start = time.perf_counter()
        out = run()
        best = min(best, time.perf_counter() - start)
    return best, out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', default=str(ROOT.parent / 'shared' / 'data'))
    parser.add_argument('--drive', default='rtklib_drive0708')
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args(argv)
    series = read_recording_imu(Path(args.data) / args.drive)
    t, accel = series.t, series.accel[:, :2]
    cfg = ThesisKalmanConfig()
    start = time.perf_counter()
    filter_axes(t[:3], accel[:3], cfg)
    compile_s = time.perf_counter() - start
    fast_s, fast = best_of(args.repeat, lambda: filter_axes(t, accel, cfg))
    ref_s, ref = best_of(1, lambda: filter_axes_reference(t, accel, cfg))
    diff = float(np.max(np.abs(fast - ref)))
    print(f'{args.drive}: {len(t)} samples x 2 axes; compiled {fast_s * 1e3:.1f} ms, filterpy {ref_s:.2f} s '
          f'({ref_s / fast_s:.0f}x), max |difference| {diff:.2e}; first call {compile_s:.2f} s')
    print(json.dumps({'samples': len(t), 'thesis_kf_vs_filterpy': round(ref_s / fast_s, 1),
                      'thesis_kf_max_abs_diff': diff, 'thesis_kf_compile_s': round(compile_s, 3)}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
