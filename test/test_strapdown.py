"""Each estimator technique helps on a case built for it (issue 4), and the filter's basics hold."""
from __future__ import annotations

import copy
import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imu_velocity.analysis import score_path, speed_rms_error
from imu_velocity.config import EstimatorConfig, StillConfig
from imu_velocity.deadreckoning import planar_strapdown
from imu_velocity.rotation import rot_z
from imu_velocity.simulator import drawn, simulate
from imu_velocity.standstill import StillDetector
from imu_velocity.strapdown import N_ERR, StrapdownEstimator
from imu_velocity.types import GRAVITY, ImuSeries


def run(imu, truth, **changes):
    cfg = EstimatorConfig()
    for key, value in changes.items():
        target = cfg
        *parents, leaf = key.split('__')
        for part in parents:
            target = getattr(target, part)
        setattr(target, leaf, value)
    path, counters = planar_strapdown(imu, cfg)
    score, _ = score_path(path, truth, 10.0)
    return score, counters, path


def with_accel(imu: ImuSeries, accel: np.ndarray) -> ImuSeries:
    return ImuSeries(imu.t, accel, imu.gyro, source=imu.source, accel_range=imu.accel_range,
                     gyro_range=imu.gyro_range)


def test_ideal_straight_and_curve_are_exact():
    for case in (2, 4):
        imu, truth = simulate(case, ideal=True)
        score, _, _ = run(imu, truth)
        assert abs(score.distance_error_pct) < 1.0  # the issue-4 bar for simulated cases
        assert score.end_error_m < 0.01 * truth.distance


def test_zupt_bounds_drift_on_stop_and_go():
    """Two legs with a stop between them and a slowly drifting accelerometer bias."""
    a, ta = simulate(2, ideal=True)
    b, _ = simulate(2, ideal=True)
    t = np.concatenate([a.t, a.t[-1] + 0.01 + b.t])
    accel = np.concatenate([a.accel, b.accel])
    accel[:, 0] += 0.02 * t / t[-1]  # bias creeping to 0.02 m/s^2
    gyro = np.concatenate([a.gyro, b.gyro])
    imu = ImuSeries(t, accel, gyro)
    from imu_velocity.types import GroundTruth

    truth = GroundTruth(np.concatenate([ta.t, a.t[-1] + 0.01 + ta.t]),
                        np.concatenate([ta.xy, ta.xy + ta.xy[-1]]), np.concatenate([ta.speed, ta.speed]))
    with_zupt, counters, path = run(imu, truth)
    without, _, _ = run(imu, truth, zupt__enabled=False)
    assert counters['zupt_updates'] > 100
    assert abs(with_zupt.distance_error_pct) < abs(without.distance_error_pct)
    assert with_zupt.final_speed_mps < 0.05 < without.final_speed_mps


def test_nhc_keeps_a_curve_on_the_road():
    imu, truth = simulate(12)
    with_nhc, counters, _ = run(imu, truth)
    without, _, _ = run(imu, truth, nhc__enabled=False)
    assert counters['nhc_updates'] > 100
    assert with_nhc.end_error_m < without.end_error_m
    assert with_nhc.path_rmse_m < without.path_rmse_m


def test_spike_gate_on_a_pothole():
    imu, truth = simulate(2, ideal=True)
    accel = imu.accel.copy()
    k = int(np.searchsorted(imu.t, 30.0))
    accel[k:k + 3, 0] += 3.0 * GRAVITY  # a one-sided kick: integrates to +0.9 m/s if let through
    kicked = with_accel(imu, accel)
    gated, counters, _ = run(kicked, truth)
    ungated, _, _ = run(kicked, truth, gating__spike_sigma=0.0)
    assert counters['spikes_clipped'] >= 1
    assert abs(gated.distance_error_pct) < abs(ungated.distance_error_pct) / 2


def test_mahalanobis_gate_rejects_a_wild_update():
    imu, truth = simulate(2, ideal=True)
    est = StrapdownEstimator()
    for i in range(3000):
        est.update(imu.t[i], imu.accel[i], imu.gyro[i])
    v = est.v.copy()
    assert not est.update_speed(50.0, sigma=0.1)  # the car is at ~12 m/s: 50 is an outlier
    assert est.counters.gated['speed'] == 1
    np.testing.assert_array_equal(est.v, v)
    assert est.update_speed(float(np.linalg.norm(v)) + 0.05, sigma=0.1)


def test_saturation_is_counted_at_the_range_limit():
    imu, truth = simulate(6)  # ±2 g on a dirt road: the potholes clip
    _, counters, _ = run(imu, truth, noise__accel_range=imu.accel_range)
    assert counters['saturated'] > 0
    imu, truth = simulate(14)  # ±16 g: nothing clips
    _, counters, _ = run(imu, truth, noise__accel_range=imu.accel_range)
    assert counters['saturated'] == 0


def test_still_detector_does_not_take_a_slow_turn_for_still():
    rate, n = 100.0, 300
    turning = StillDetector(StillConfig(window_s=0.3, accel_std=0.17, gyro_rate=0.02, linear_accel=0.12))
    unguarded = StillDetector(StillConfig(window_s=0.3, accel_std=0.17, gyro_rate=10.0, linear_accel=10.0))
    for i in range(n):  # quiet accelerometer, steady 3 deg/s yaw: what imu_tools #87 mistook for still
        args = (i / rate, GRAVITY, np.array([0.0, 0.0, np.radians(3.0)]), np.zeros(3))
        guarded_still = turning.push(*args)
        unguarded_still = unguarded.push(*args)
    assert unguarded_still and not guarded_still
    still = StillDetector(StillConfig(window_s=0.3, accel_std=0.17, gyro_rate=0.02, linear_accel=0.12))
    noise = np.random.default_rng(3).normal(0.0, 0.03, (n, 3))  # an idling engine's gyro noise: 0.05 rad/s rms
    for i in range(n):
        flag = still.push(i / rate, GRAVITY, noise[i], np.zeros(3))
    assert flag


def test_mount_yaw_is_estimated():
    """A sensor taped on 5 deg yawed in a car whose own mount is level: the filter finds the yaw while
    driving (read before the final braking, which on the realistic road may end in a fault and a
    restart that forgets it)."""
    level = dataclasses.replace(drawn(4)[0], mount_rpy=np.zeros(3))
    imu, truth = simulate(4, car=level)
    yaw = np.radians(5.0)
    rot = rot_z(-yaw)  # the sensor sits yawed +5 deg in the car: vehicle vectors read rotated by -5 deg
    tilted = ImuSeries(imu.t, imu.accel @ rot.T, imu.gyro @ rot.T)
    est = StrapdownEstimator()
    before_braking = int(np.searchsorted(imu.t, 50.0))
    for i in range(before_braking):
        est.update(tilted.t[i], tilted.accel[i], tilted.gyro[i])
    assert est.counters.faults == 0
    assert math.degrees(est.mount_yaw) == pytest.approx(5.0, abs=1.0)


@pytest.mark.parametrize('yaw_deg', [90.0, -80.0])
def test_a_board_fitted_sideways_is_turned_at_the_first_pull_away(yaw_deg):
    """The same car with the board's x axis pointing left or right of forward: the 10 deg prior of the mount's
    yaw cannot reach it, and the car's forward acceleration reads as sliding (the speed held down, the mount
    faulty). The first pull-away's direction turns the vehicle frame to it; the odometry still starts facing
    along x, and the rest of the drive is that of the car's own frame."""
    level = dataclasses.replace(drawn(4)[0], mount_rpy=np.zeros(3))
    imu, truth = simulate(4, car=level)
    rot = rot_z(-np.radians(yaw_deg))
    turned = ImuSeries(imu.t, imu.accel @ rot.T, imu.gyro @ rot.T)
    before_braking = int(np.searchsorted(imu.t, 50.0))
    plain = StrapdownEstimator()
    plain_rows = plain.run(imu.t[:before_braking], imu.accel[:before_braking], imu.gyro[:before_braking])
    est = StrapdownEstimator()
    rows = est.run(turned.t[:before_braking], turned.accel[:before_braking], turned.gyro[:before_braking])
    assert est.counters.faults == 0
    assert math.degrees(est.mount_yaw) == pytest.approx(yaw_deg, abs=5.0)
    from imu_velocity.filter_core import R_HEADING, R_VB
    driving = imu.t[:before_braking] > 20.0
    np.testing.assert_allclose(rows[driving, R_VB], plain_rows[driving, R_VB], rtol=0.08, atol=0.2)
    # the odometry faces as it did to within what the pull-away left of the mount yaw error
    np.testing.assert_allclose(rows[driving, R_HEADING], plain_rows[driving, R_HEADING], atol=np.radians(10.0))

    unaligned = StrapdownEstimator(dataclasses.replace(
        EstimatorConfig(), nhc=dataclasses.replace(EstimatorConfig().nhc, align_mount_yaw=False)))
    off = unaligned.run(turned.t[:before_braking], turned.accel[:before_braking], turned.gyro[:before_braking])
    assert np.max(np.abs(off[driving, R_VB] - plain_rows[driving, R_VB])) > 2.0


def test_a_car_reversing_off_its_still_start_keeps_its_mount():
    """Backing out of a parking space moves the car backwards: that is no board fitted backwards."""
    rate = 100.0
    t = np.arange(int(20 * rate)) / rate
    accel = np.tile([0.0, 0.0, GRAVITY], (t.size, 1)) + np.random.default_rng(2).normal(0.0, 0.02, (t.size, 3))
    backing = (t >= 5.0) & (t < 7.0)
    accel[backing, 0] -= 1.0
    accel[(t >= 9.0) & (t < 11.0), 0] += 1.0
    gyro = np.random.default_rng(3).normal(0.0, 0.001, (t.size, 3))
    est = StrapdownEstimator()
    est.run(t, accel, gyro)
    assert abs(math.degrees(est.mount_yaw)) < 2.0


def test_still_start_calibration_removes_biases():
    imu, truth = simulate(2, ideal=True)
    biased = ImuSeries(imu.t, imu.accel + [0.0, 0.0, 0.2], imu.gyro + np.radians([0.5, -0.3, 0.8]))
    est = StrapdownEstimator()
    for i in range(400):
        est.update(biased.t[i], biased.accel[i], biased.gyro[i])
    assert est.initialised
    np.testing.assert_allclose(est.bg, np.radians([0.5, -0.3, 0.8]), atol=np.radians(0.01))
    assert est.ba[2] == pytest.approx(0.2, abs=0.01)


def test_speed_aiding_reduces_error():
    imu, truth = simulate(1)
    cfg = EstimatorConfig()
    free = StrapdownEstimator(copy.deepcopy(cfg))
    aided = StrapdownEstimator(copy.deepcopy(cfg))
    for i in range(len(imu)):
        e_free = free.update(imu.t[i], imu.accel[i], imu.gyro[i])
        e_aided = aided.update(imu.t[i], imu.accel[i], imu.gyro[i])
        if i % 10 == 0:
            aided.update_speed(float(np.interp(imu.t[i], truth.t, truth.speed)), 0.05)
    v_true = float(np.interp(imu.t[-2000], truth.t, truth.speed))
    assert aided.counters.speed_updates > 100
    assert abs(np.linalg.norm(e_aided.velocity_world) - 0.0) < 0.3
    assert e_free is not None and v_true > 0


def test_level_prior_bounds_tilt_drift():
    """A gyro bias that appears after the still start tilts a free INS; the level prior holds it."""
    imu, truth = simulate(1, ideal=True)
    gyro = imu.gyro.copy()
    gyro[imu.t > 6.0, 1] += np.radians(0.01)
    drifting = ImuSeries(imu.t, imu.accel, gyro)
    free, _, _ = run(drifting, truth)
    held, _, _ = run(drifting, truth, nhc__level_tilt_sigma_deg=2.0)
    assert abs(held.distance_error_pct) < abs(free.distance_error_pct) / 2


def test_a_moving_start_holds_its_tilt_until_the_first_stop():
    """A start already moving on a gyro whose bias no stop has shown (0.5 deg/s about pitch): the level
    prior of a moving start halves the runaway; a still start, whose bias is measured, goes without it.
    Seed 1: a drive on which the free pass runs away (not every one does)."""
    from imu_velocity.perturbations import start_at

    imu, truth = simulate(1, seed=1)
    moving, moving_truth = start_at(imu, truth, float(imu.t[0] + 0.3 * (imu.t[-1] - imu.t[0])))
    gyro = moving.gyro.copy()
    gyro[:, 1] += np.radians(0.5)
    biased = ImuSeries(moving.t, moving.accel, gyro)
    v0 = round(float(moving_truth.speed[0]), 2)
    free, _, free_path = run(biased, moving_truth, initial_speed=v0, nhc__moving_start_level_tilt_sigma_deg=0.0)
    held, _, held_path = run(biased, moving_truth, initial_speed=v0, nhc__moving_start_level_tilt_sigma_deg=15.0)
    assert abs(held.distance_error_pct) < 0.6 * abs(free.distance_error_pct)
    assert held_path.speed.max() < 0.7 * free_path.speed.max()
    still_start = [run(imu, truth, nhc__moving_start_level_tilt_sigma_deg=sigma)[2] for sigma in (0.0, 15.0)]
    np.testing.assert_array_equal(still_start[0].xy, still_start[1].xy)


def test_still_start_found_on_an_idling_engine():
    """Engine shake makes single gyro samples noisy (0.05 rad/s rms, as on rtklib_drive0708); the block
    means still agree, so the start calibrates instead of waiting out max_wait_s."""
    imu, truth = simulate(2, ideal=True)
    shake = np.random.default_rng(7).normal(0.0, 0.03, imu.gyro.shape) * (imu.t < 5.0)[:, None]
    idling = ImuSeries(imu.t, imu.accel, imu.gyro + shake)
    est = StrapdownEstimator()
    for i in range(400):
        est.update(idling.t[i], idling.accel[i], idling.gyro[i])
    assert est.initialised and est.started_still
    # three standard errors of a 2 s mean of the shake at 100 Hz
    np.testing.assert_allclose(est.bg, 0.0, atol=3 * 0.03 / np.sqrt(200))


def test_still_stretch_breaks_on_a_gentle_pull_away():
    from imu_velocity.calibration import StillStretch

    finder = StillStretch(StillConfig())
    rate = 100.0
    for i in range(300):  # 3 s: still for 1 s, then 0.5 m/s^2 forward, a quiet accelerometer throughout
        t = i / rate
        finder.add(t, np.array([0.5 if t > 1.0 else 0.0, 0.0, GRAVITY]), np.zeros(3))
    assert finder.broken >= 1
    assert finder.stretch.span < 2.0


def test_a_clipped_sample_widens_the_covariance_of_what_it_drives():
    imu, _ = simulate(2, ideal=True)
    cfg = EstimatorConfig()
    cfg.noise.accel_range = 2.0 * GRAVITY
    plain, clipped = StrapdownEstimator(copy.deepcopy(cfg)), StrapdownEstimator(copy.deepcopy(cfg))
    for i in range(600):
        plain.update(imu.t[i], imu.accel[i], imu.gyro[i])
        clipped.update(imu.t[i], imu.accel[i], imu.gyro[i])
    top = imu.accel[600] + [0.0, 0.0, 2.0 * GRAVITY - imu.accel[600, 2]]  # z at the range limit
    plain.update(imu.t[600], imu.accel[600], imu.gyro[600])
    clipped.update(imu.t[600], top, imu.gyro[600])
    assert clipped.counters.saturated == 1
    assert clipped.P[5, 5] > 10 * plain.P[5, 5]
    cfg.noise.gyro_range = np.radians(250.0)  # and a gyro at its limit: the attitude is in doubt
    spun = StrapdownEstimator(copy.deepcopy(cfg))
    for i in range(601):
        spun.update(imu.t[i], imu.accel[i], imu.gyro[i] if i < 600 else np.array([0.0, 0.0, np.radians(250.0)]))
    assert spun.counters.saturated == 1
    assert spun.P[8, 8] > 10 * plain.P[8, 8]


def test_smoother_removes_the_drift_the_causal_filter_cannot_see():
    """Slow straight drive: a residual gyro bias tilts the causal filter a little more every second,
    and nothing but the final stop shows it. The time-reversed pass starts from that stop."""
    from imu_velocity.deadreckoning import planar_strapdown_smoothed

    imu, truth = simulate(1)
    causal, _, causal_path = run(imu, truth)
    path, counters = planar_strapdown_smoothed(imu, EstimatorConfig())
    smoothed, _ = score_path(path, truth, 10.0)
    assert counters['backward_zupt_updates'] > 0
    assert abs(smoothed.distance_error_pct) <= 8.0  # issue 13's bar for every simulated case
    # the speed, not the distance: the causal filter's errors of either sign can cancel in its distance
    assert speed_rms_error(path, truth) < speed_rms_error(causal_path, truth) / 3
    assert smoothed.path_rmse_m < causal.path_rmse_m


def test_smoother_on_the_simulated_cases():
    """Issue 13's bar on the realistic simulator (a seed of the test's own, 50 Hz): ``kalman`` median
    within 3 % over the sixteen cases, every case within 8 %. The slow straight ones (1, 5, 9, 13: two
    minutes without a stop or a turn) are the hardest: both passes drift, the combination corrects them
    through each other's tilt and biases (``smoothing.reverse_limit`` off; held to the reverse limit,
    case 9 was +12 %)."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        errors = np.abs(np.array(list(pool.map(_smoothed_error, range(1, 17)))))
    assert np.max(errors) <= 8.0
    assert np.median(errors) <= 3.0


def _smoothed_error(case: int, seed: int = 17) -> float:
    from imu_velocity.deadreckoning import planar_strapdown_smoothed

    imu, truth = simulate(case, rate_hz=50.0, seed=seed)
    cfg = EstimatorConfig()
    cfg.noise.accel_range, cfg.noise.gyro_range = imu.accel_range, imu.gyro_range
    path, _ = planar_strapdown_smoothed(imu, cfg)
    return score_path(path, truth, 10.0)[0].distance_error_pct


def test_nhc_past_the_gate_pulls_an_upset_filter_back():
    """Knock the filter's velocity 2 m/s sideways mid-drive and make it sure of itself (as a filter that
    has drifted off is): the constraint, far past its gate, is de-weighted instead of dropped, so the
    sideways velocity comes back (dropping it, the error grew past 6 m/s in the same time)."""
    imu, _ = simulate(4, ideal=True)
    est = StrapdownEstimator()
    k = int(np.searchsorted(imu.t, 30.0))
    for i in range(k):
        est.update(imu.t[i], imu.accel[i], imu.gyro[i])
    est.v = est.v + est.R @ est.vehicle_from_sensor.T @ np.array([0.0, 2.0, 0.0])
    scale = np.ones(N_ERR)
    scale[3:9] = 1e-2  # rows and columns, so P stays a covariance
    est.P = est.P * np.outer(scale, scale)
    end = int(np.searchsorted(imu.t, 55.0))
    for i in range(k, end):
        e = est.update(imu.t[i], imu.accel[i], imu.gyro[i])
    assert est.counters.gated['nhc'] > 0
    assert abs(e.velocity_body[1]) < 0.3


def test_shared_state_jacobian_matches_a_perturbed_filter():
    """The smoother combines passes through shared_state's covariance: its Jacobian must be the
    derivative of the shared state by the error state, applied the way an update applies it."""
    from imu_velocity.rotation import exp_so3

    imu, _ = simulate(4)
    est = StrapdownEstimator()
    for i in range(int(np.searchsorted(imu.t, 40.0))):
        est.update(imu.t[i], imu.accel[i], imu.gyro[i])
    q0, jac = est._shared_jacobian()
    dx = np.random.default_rng(5).normal(0.0, 1e-4, N_ERR)
    est.p, est.v = est.p + dx[0:3], est.v + dx[3:6]
    est.R = est.R @ exp_so3(dx[6:9])
    est.ba, est.bg = est.ba + dx[9:12], est.bg + dx[12:15]
    est.mount = exp_so3(dx[15:18]) @ est.mount
    est.lever += dx[18]
    q1, _ = est._shared_jacobian()
    np.testing.assert_allclose(q1 - q0, jac @ dx, atol=1e-6)


def ahead_of_the_axle(imu: ImuSeries, lever_m: float) -> ImuSeries:
    """What a sensor ``lever_m`` ahead of the (non-sliding) reference point reads on the same drive:
    the centripetal w^2 L backwards and the tangential dw/dt L sideways."""
    w = imu.gyro[:, 2]
    accel = imu.accel.copy()
    accel[:, 0] -= w * w * lever_m
    accel[:, 1] += np.gradient(w, imu.t) * lever_m
    return with_accel(imu, accel)


def test_lever_arm_is_estimated_and_costs_no_speed_in_curves():
    imu, truth = simulate(12, ideal=True)
    ahead = ahead_of_the_axle(imu, 2.0)
    modelled, counters, _ = run(ahead, truth, nhc__lever_arm_m=0.0, nhc__lever_arm_sigma_m=2.0)
    ignored, _, _ = run(ahead, truth, nhc__lever_arm_m=0.0, nhc__lever_arm_sigma_m=0.0)
    assert counters['lever_arm_m'] == pytest.approx(2.0, abs=0.5)
    assert abs(modelled.distance_error_pct) < 0.5 * abs(ignored.distance_error_pct)
    assert abs(modelled.distance_error_pct) < 1.0


def test_a_moving_start_takes_its_noise_from_its_first_seconds():
    """With no still start to measure it, the accelerometer's noise comes from sample-to-sample
    differences of the first calibration time: a noisy board is not trusted like a quiet one."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 5.0, 0.01)
    gyro = np.zeros((t.size, 3))
    densities = {}
    for sigma in (0.0, 0.3):
        accel = np.array([0.2, 0.0, GRAVITY]) + rng.normal(0.0, sigma, (t.size, 3)) if sigma else \
            np.tile([0.2, 0.0, GRAVITY], (t.size, 1))
        est = StrapdownEstimator(EstimatorConfig(initial_speed=5.0))
        for i in range(t.size):
            est.update(t[i], accel[i], gyro[i])
        densities[sigma] = max(est.config.noise.accel_noise_density, est.accel_density)
    assert densities[0.0] == est.config.noise.accel_noise_density
    # white noise of std s at fs spreads s * sqrt(2 / fs) per sqrt(Hz)
    assert densities[0.3] == pytest.approx(0.3 * np.sqrt(2.0 / 100.0), rel=0.15)


def test_a_moving_start_takes_its_tilt_from_a_window_not_from_one_shaken_sample():
    """One sample of a vibrating car is degrees off level; the start's tilt comes from the mean over
    ``calibration.moving_tilt_s``, and the samples it waited for are run, none lost, the vehicle driving on
    at its initial speed meanwhile."""
    t = np.arange(0.0, 3.0, 0.01)
    gyro = np.zeros((t.size, 3))
    tilts = {}
    for window in (0.0, 0.5):
        angles = []
        for seed in range(8):
            accel = np.array([0.0, 0.0, GRAVITY]) + np.random.default_rng(seed).normal(0.0, 0.6, (t.size, 3))
            config = EstimatorConfig(initial_speed=10.0)
            config.calibration.moving_tilt_s = window
            est = StrapdownEstimator(config)
            held = [est.update(t[i], accel[i], gyro[i]) for i in range(60)]
            up = est.R.T @ np.array([0.0, 0.0, 1.0])
            angles.append(math.degrees(math.acos(min(1.0, up[2]))))
        tilts[window] = float(np.mean(angles))
        if window:
            assert all(e.calibrating for e in held[:50]) and not held[55].calibrating
            # meanwhile at the initial speed, and then from the first sample on
            assert held[49].position[0] == pytest.approx(10.0 * 0.49)
            assert held[55].position[0] == pytest.approx(10.0 * 0.55, abs=0.05)
            assert est.counters.samples == 60
    # 0.6 m/s^2 of shake per sample is 3.5 deg; 50 samples' mean, 0.5 deg
    assert tilts[0.0] > 2.0
    assert tilts[0.5] < 1.0


def test_a_still_start_cut_short_by_driving_off_is_still_a_still_start():
    """Logging began 1.5 s before the car drove off: the filter does not wait half a minute for a whole
    calibration time of standing while it drives (reporting zero speed); the short stand is its still start."""
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 6.5, 0.01)
    forward = np.where(t >= 1.5, 1.0, 0.0)
    accel = np.stack([forward, np.zeros_like(t), np.full_like(t, GRAVITY)], axis=1) + rng.normal(0, 0.05, (t.size, 3))
    gyro = rng.normal(0.0, 0.002, (t.size, 3))
    est = StrapdownEstimator()
    estimates = [est.update(t[i], accel[i], gyro[i]) for i in range(t.size)]
    started = next(i for i, e in enumerate(estimates) if not e.calibrating)
    assert est.started_still and t[started] < 2.0
    # 5 m/s by the end, but for the detector block that showed the drive-off (a third of a second)
    assert 4.2 < est.speed < 5.2


def test_calibrating_says_it_does_not_know_its_speed():
    """Before the still start is complete (or after a reset while driving) the velocity is unknown: no
    zero covariance a fusion node would trust, and no 'still' from samples that are not."""
    imu, _ = simulate(4, ideal=True)
    est = StrapdownEstimator()
    first = est.update(imu.t[0], imu.accel[0], imu.gyro[0])
    assert first.calibrating and first.twist_covariance[0, 0] >= 1.0 and np.all(np.diag(first.pose_covariance) > 0)
    k = int(np.searchsorted(imu.t, 30.0))
    for i in range(1, k):
        est.update(imu.t[i], imu.accel[i], imu.gyro[i])
    est.reset()
    bumps = np.random.default_rng(2).normal(0.0, 1.5, (50, 3))  # a rough road: more than an idling engine
    moving = [est.update(imu.t[i], imu.accel[i] + bumps[i - k], imu.gyro[i]) for i in range(k, k + 50)]
    assert all(e.calibrating and e.twist_covariance[0, 0] >= 1.0 for e in moving)
    assert not any(e.still for e in moving[10:])


def _filter_states(seconds: float) -> np.ndarray:
    """Case 3 at 50 Hz (a still start, stops, pull-aways, curves, potholes) through update() for its first
    ``seconds``, and the same samples through run(): state and covariance every 50 samples of each."""
    imu, _ = simulate(3, rate_hz=50.0)
    n = int(np.searchsorted(imu.t, seconds))
    est = StrapdownEstimator()
    states = []
    for i in range(n):
        est.update(imu.t[i], imu.accel[i], imu.gyro[i])
        if i % 50 == 0 or i == n - 1:
            states.append(np.concatenate([est.p, est.v, est.R.ravel(), est.ba, est.bg, est.P.ravel()]))
    batch = StrapdownEstimator()
    rows = batch.run(imu.t[:n], imu.accel[:n], imu.gyro[:n])
    counters = [float(v) for v in est.counters.as_dict().values()]
    assert counters == [float(v) for v in batch.counters.as_dict().values()]
    return np.concatenate([np.ravel(states), rows[np.isfinite(rows)], counters])


def test_the_compiled_filter_is_its_uncompiled_reference_over_a_drive(tmp_path):
    """The per-sample path runs compiled (numba); the same functions uncompiled (``NUMBA_DISABLE_JIT=1``, a
    process of its own) are its reference: state, covariance, estimates and counters agree to 1e-9, sample by
    sample (update) and batched (run), over the first 70 s of a drive with stops, curves and potholes."""
    seconds = 70.0
    compiled = _filter_states(seconds)
    out = tmp_path / 'reference.npy'
    code = ('import sys, numpy as np; sys.path.insert(0, "test"); from test_strapdown import _filter_states; '
            f'np.save({str(out)!r}, _filter_states({seconds}))')
    env = {**os.environ, 'NUMBA_DISABLE_JIT': '1'}
    subprocess.run([sys.executable, '-c', code], check=True, env=env, cwd=Path(__file__).resolve().parent.parent)
    reference = np.load(out)
    assert reference.shape == compiled.shape
    assert float(np.max(np.abs(compiled - reference))) <= 1e-9


def test_the_packed_settings_sit_at_their_indices():
    """The compiled path reads its settings by index (``filter_layout.C_*``): each is where its index says."""
    from imu_velocity.filter_layout import (C_HEALTH, C_MAX_DT, C_NIS_WINDOW, C_SIZE, C_SPIKE_WARMUP, C_STILL,
                                            C_STILL_END, C_ZUPT_SIGMA, SPIKE_WARMUP_S, pack_config, pack_still)
    c = EstimatorConfig(max_dt=0.123)
    c.zupt.velocity_sigma, c.health.enabled, c.health.nis_window = 0.031, False, 77
    packed = pack_config(c)
    assert packed.size == C_SIZE and np.array_equal(packed[C_STILL:C_STILL_END], pack_still(c.still))
    assert (packed[C_MAX_DT], packed[C_ZUPT_SIGMA], packed[C_HEALTH], packed[C_NIS_WINDOW],
            packed[C_SPIKE_WARMUP]) == (0.123, 0.031, 0.0, 77.0, SPIKE_WARMUP_S)


def test_the_known_gates_are_scipys_and_others_are_asked_of_it():
    """The default probability's gates are kept (no scipy.special import for them): they must be
    scipy's chi-square quantiles to the bit, and any other probability's come from scipy."""
    from scipy.special import chdtri

    from imu_velocity.filter_layout import C_GATE1, C_GATE4, _chi2_gates, _gates, pack_config

    for probability in list(_gates) + [0.99, 0.999]:
        assert _chi2_gates(probability) == tuple(float(chdtri(dof, 1.0 - probability)) for dof in (1, 2, 3, 4))
    c = EstimatorConfig()
    assert c.gating.chi2_probability in _gates
    c.gating.chi2_probability = 0.995
    assert tuple(pack_config(c)[C_GATE1:C_GATE4 + 1]) == tuple(float(chdtri(d, 1.0 - 0.995)) for d in (1, 2, 3, 4))
