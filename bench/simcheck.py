"""The simulator beside the shared real drives (issue 13): vibration, noise and what the baselines do.

For every shared car drive that starts still and every simulated case (seeded, 100 Hz): the RMS of
the high-passed accelerometer and gyro per axis while standing and while driving, the sensor's Allan
deviation over its longest standstill, the spectra of standing and driving, and the trapezoidal
baseline's distance error. Writes ``docs/simulator_vs_real.png`` (spectra and Allan deviation) and,
with ``--readme``, the README's table between ``<!-- simcheck:start -->`` and ``<!-- simcheck:end -->``.
The last line printed is JSON: ``{"real_trapezoidal_median_pct", "sim_trapezoidal_median_pct",
"sim_trapezoidal_over", "sim_cases"}``.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.signal import welch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from imu_velocity.bagio import read_recording_imu, read_recording_truth  # noqa: E402
from imu_velocity.deadreckoning import baseline_inputs, planar_by_integral  # noqa: E402
from imu_velocity.integration import RunningTrapezoid  # noqa: E402
from imu_velocity.noise import allan_deviation  # noqa: E402
from imu_velocity.simulator import CASES, DEFAULT_SEED, simulate  # noqa: E402
from imu_velocity.types import path_length  # noqa: E402

STILL_START_DRIVES = ('rtklib_drive0708', 'wid_trial02', 'wid_trial03', 'wid_trial04', 'wid_trial07')
STILL_SPEED, DRIVING_SPEED = 0.02, 3.0


@dataclass
class Profile:
    name: str
    real: bool
    still_accel: np.ndarray
    still_gyro: np.ndarray
    driving_accel: np.ndarray
    driving_gyro: np.ndarray
    trapezoidal_pct: float
    psd: dict
    allan: tuple


def _high_pass_rms(x: np.ndarray, fs: float, mask: np.ndarray) -> np.ndarray:
    hp = x - uniform_filter1d(x, max(int(fs), 3), axis=0)
    return np.sqrt(np.mean(hp[mask] ** 2, axis=0)) if mask.any() else np.full(3, np.nan)


def _longest(mask: np.ndarray) -> slice:
    best, start, run = slice(0, 0), None, 0
    for i, m in enumerate(np.append(mask, False)):
        if m and start is None:
            start = i
        elif not m and start is not None:
            if i - start > run:
                best, run = slice(start, i), i - start
            start = None
    return best


def profile(args: tuple[str, str | None, int]) -> Profile:
    name, data, seed = args
    if data is None:
        imu, truth = simulate(int(name[4:6]), 100.0, seed)
    else:
        imu, truth = read_recording_imu(Path(data) / name), read_recording_truth(Path(data) / name)
    fs = imu.rate_hz
    speed = np.interp(imu.t, truth.t, truth.speed)
    still, driving = speed < STILL_SPEED, speed > DRIVING_SPEED
    accel, gyro = baseline_inputs(imu, True)
    path = planar_by_integral('trapezoidal', imu.t, accel, gyro, RunningTrapezoid)
    psd = {}
    for label, mask in (('still', still), ('driving', driving)):
        part = _longest(mask)
        n = min(int(4 * fs), part.stop - part.start)
        f, pa = welch(imu.accel[part, 2] - imu.accel[part, 2].mean(), fs, nperseg=n)
        _, pg = welch(imu.gyro[part, 1] - imu.gyro[part, 1].mean(), fs, nperseg=n)
        psd[label] = (f, pa, pg)
    rest = _longest(still)
    allan = allan_deviation(imu.gyro[rest, 1], fs)
    return Profile(name, data is not None, _high_pass_rms(imu.accel, fs, still), _high_pass_rms(imu.gyro, fs, still),
                   _high_pass_rms(imu.accel, fs, driving), _high_pass_rms(imu.gyro, fs, driving),
                   100.0 * (path_length(path.xy) / truth.distance - 1.0), psd, allan)


def figure(profiles: list[Profile], out: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    panels = [(axes[0, 0], 'still', 1, 'accel z PSD standing, (m/s²)²/Hz'),
              (axes[0, 1], 'driving', 1, 'accel z PSD driving, (m/s²)²/Hz'),
              (axes[1, 0], 'driving', 2, 'gyro y PSD driving, (rad/s)²/Hz')]
    for ax, label, k, title in panels:
        for p in profiles:
            f, *psd = p.psd[label]
            ax.semilogy(f, psd[k - 1], color='tab:red' if p.real else 'tab:blue', alpha=0.6 if p.real else 0.25,
                        lw=1.2 if p.real else 0.8)
        ax.set_title(title)
        ax.set_xlabel('Hz')
    ax = axes[1, 1]
    for p in profiles:
        tau, adev = p.allan
        ax.loglog(tau, adev, color='tab:red' if p.real else 'tab:blue', alpha=0.6 if p.real else 0.25)
    ax.set_title('gyro y Allan deviation over the longest standstill, rad/s')
    ax.set_xlabel('τ, s')
    for a in axes.flat:
        a.plot([], [], color='tab:red', label='shared real drives')
        a.plot([], [], color='tab:blue', label='simulated cases')
        a.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)


def table(profiles: list[Profile]) -> str:
    def cells(v: np.ndarray, scale: float = 1.0) -> str:
        return ' / '.join(f'{x * scale:.2f}' for x in v)

    lines = ['| recording | standing accel x/y/z m/s² | standing gyro °/s | driving accel m/s² | driving gyro °/s '
             '| trapezoidal dist err % |', '|---|---|---|---|---|---|']
    for p in profiles:
        lines.append(f'| {p.name} | {cells(p.still_accel)} | {cells(p.still_gyro, 180 / np.pi)} | '
                     f'{cells(p.driving_accel)} | {cells(p.driving_gyro, 180 / np.pi)} | {p.trapezoidal_pct:+.0f} |')
    return '\n'.join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', default=str(REPO.parent / 'shared' / 'data'))
    parser.add_argument('--seed', type=int, default=DEFAULT_SEED)
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--readme', help='README to update between the simcheck markers')
    args = parser.parse_args()
    jobs = [(d, args.data, 0) for d in STILL_START_DRIVES if (Path(args.data) / d).exists()]
    jobs += [(sc.name, None, args.seed) for sc in CASES]
    with ProcessPoolExecutor(args.jobs) as pool:
        profiles = list(pool.map(profile, jobs))
    figure(profiles, REPO / 'docs' / 'simulator_vs_real.png')
    text = table(profiles)
    print(text)
    if args.readme:
        readme = Path(args.readme)
        body = readme.read_text()
        start, end = '<!-- simcheck:start -->', '<!-- simcheck:end -->'
        head, rest = body.split(start, 1)
        readme.write_text(head + start + '\n' + text + '\n' + end + rest.split(end, 1)[1])
    real = [p.trapezoidal_pct for p in profiles if p.real]
    sim = np.array([p.trapezoidal_pct for p in profiles if not p.real])
    print(json.dumps({'real_trapezoidal_median_pct': round(float(np.median(np.abs(real))), 1) if real else None,
                      'sim_trapezoidal_median_pct': round(float(np.median(np.abs(sim))), 1),
                      'sim_trapezoidal_over': int(np.sum(sim > 0)), 'sim_cases': int(sim.size)}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
