from __future__ import annotations

import numpy as np
import pytest
import yaml

from imu_velocity.bagwriter import write_bag
from imu_velocity.cli import main
from imu_velocity.errors import ImuVelocityError
from imu_velocity.noise import allan_deviation, estimate_noise
from imu_velocity.types import GRAVITY, ImuSeries


def still(seconds=200.0, rate=100.0, accel_density=0.004, gyro_density=1e-4, gyro_rw=0.0, seed=0):
    rng = np.random.default_rng(seed)
    n = int(seconds * rate)
    t = np.arange(n) / rate
    accel = rng.normal(0, accel_density * np.sqrt(rate), (n, 3)) + [0.0, 0.0, GRAVITY]
    gyro = rng.normal(0, gyro_density * np.sqrt(rate), (n, 3))
    gyro += np.cumsum(rng.normal(0, gyro_rw / np.sqrt(rate), (n, 3)), axis=0)
    return ImuSeries(t, accel, gyro)


def test_white_noise_allan_slope_and_density():
    s = still()
    tau, adev = allan_deviation(s.accel[:, 0], 100.0)
    slope = np.polyfit(np.log(tau[tau < 10]), np.log(adev[tau < 10]), 1)[0]
    assert slope == pytest.approx(-0.5, abs=0.05)
    est = estimate_noise(s)
    for axis in est.accel:
        assert axis.density == pytest.approx(0.004, rel=0.1)
    for axis in est.gyro:
        assert axis.density == pytest.approx(1e-4, rel=0.1)


def test_bias_random_walk_is_seen():
    quiet = estimate_noise(still(gyro_rw=0.0))
    drifting = estimate_noise(still(gyro_rw=1e-4))
    assert drifting.gyro[0].bias_random_walk > 3 * quiet.gyro[0].bias_random_walk


def test_too_short_is_refused():
    with pytest.raises(ImuVelocityError, match='at least 20 s'):
        estimate_noise(still(seconds=5.0))


def test_cli_writes_estimator_config(tmp_path):
    write_bag(tmp_path / 'still', still(seconds=60.0))
    out = tmp_path / 'noise.yaml'
    assert main(['noise', str(tmp_path / 'still'), '--out', str(out), '--inflate', '2']) == 0
    params = yaml.safe_load(out.read_text())['velocity_estimator']['ros__parameters']['noise']
    assert params['accel_noise_density'] == pytest.approx(0.008, rel=0.15)
    # the file is a valid estimator config
    assert main(['compare', str(tmp_path / 'still'), '--out', str(tmp_path / 'o'), '--config', str(out),
                 '--no-figures']) == 0


def test_a_recording_that_moves_is_refused(tmp_path, capsys):
    from imu_velocity.simulator import simulate

    imu, _ = simulate(2)
    path = write_bag(tmp_path / 'drive', imu)
    assert main(['noise', str(path)]) == 1
    assert 'not still' in capsys.readouterr().err
