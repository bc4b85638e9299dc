"""Stop-by-stop smoothing: segments end at stops, as soon as a stop is long enough, the same in a
worker process as in-process, and the result beats the forward pass."""
from __future__ import annotations

import numpy as np
import pytest

from imu_velocity.analysis import score_path, speed_rms_error
from imu_velocity.config import EstimatorConfig
from imu_velocity.deadreckoning import planar_strapdown, planar_strapdown_smoothed
from imu_velocity.simulator import URBAN_CASE, simulate
from imu_velocity.smoother_worker import SmootherWorker
from imu_velocity.smoothing import StopSmoother, smooth_samples
from imu_velocity.types import GroundTruth, ImuSeries


def two_legs() -> tuple[ImuSeries, GroundTruth, list[float]]:
    """The first two legs of the urban route: a stop-and-go run, cut 4 s into the second stop.
    Returns where each stop begins."""
    imu, truth = simulate(URBAN_CASE)
    moving = truth.speed > 0.01
    stops = [float(truth.t[k + 1]) for k in np.flatnonzero(moving[:-1] & ~moving[1:])][:2]
    end = stops[1] + 4.0
    keep, keep_truth = imu.t <= end, truth.t <= end
    cut = ImuSeries(imu.t[keep], imu.accel[keep], imu.gyro[keep], accel_range=imu.accel_range,
                    gyro_range=imu.gyro_range)
    return cut, GroundTruth(truth.t[keep_truth], truth.xy[keep_truth], truth.speed[keep_truth],
                            truth.yaw[keep_truth]), stops


def test_a_stop_ends_a_segment_when_the_vehicle_drives_off():
    """The segment takes in the whole stop (its backward pass calibrates on all of it) and is
    smoothed as soon as the vehicle pulls away; the last one when the data ends."""
    imu, truth, stops = two_legs()
    smoother = StopSmoother(EstimatorConfig())
    closed_at = []
    for i in range(len(imu)):
        if smoother.add(imu.t[i], imu.accel[i], imu.gyro[i]) is not None:
            closed_at.append(imu.t[i])
    pull_away = truth.t[np.flatnonzero((truth.t > stops[0]) & (truth.speed > 0.01))[0]]
    assert len(closed_at) == 1
    assert pull_away - 0.5 <= closed_at[0] <= pull_away + 1.0
    first = smoother.segments[0]
    # a pull-away starts from zero acceleration: the samples show it a moment after the truth's speed does
    assert stops[0] + EstimatorConfig().smoothing.stop_duration_s < first.t[-1] <= pull_away + 0.3
    assert smoother.finish() is not None
    assert [s.ends_at_stop for s in smoother.segments] == [True, True]
    # the segments join up: one path, time running on
    t = np.concatenate([s.t for s in smoother.segments])
    assert t.size == len(imu) and np.all(np.diff(t) > 0)


def test_stop_by_stop_smoothing_beats_the_forward_pass_on_stop_and_go():
    imu, truth, _ = two_legs()
    forward, _ = planar_strapdown(imu, EstimatorConfig())
    smoothed, counters = planar_strapdown_smoothed(imu, EstimatorConfig())
    f, _ = score_path(forward, truth, 10.0)
    s, _ = score_path(smoothed, truth, 10.0)
    assert counters['segments'] == 2
    assert abs(s.distance_error_pct) <= 1.0
    # the speed, not the distance: a forward pass's errors of either sign can cancel in its distance
    assert speed_rms_error(smoothed, truth) < speed_rms_error(forward, truth) / 3
    assert s.end_error_m < 0.03 * truth.distance  # the real drives: 0.4-3.9 % (gyro scale errors turn the path)


def _moving_start_legs(gyro_bias_dps: list[float]) -> list:
    """The urban case's first three legs, each from 30 % in (moving) to its stop, with this gyro bias added: the
    smoothed score of each."""
    imu, truth = simulate(URBAN_CASE, rate_hz=50.0)
    moving = truth.speed > 0.01
    starts = [float(truth.t[k + 1]) for k in np.flatnonzero(~moving[:-1] & moving[1:])]
    stops = [float(truth.t[k + 1]) for k in np.flatnonzero(moving[:-1] & ~moving[1:])]
    scores = []
    for leg in range(3):
        begin, end = starts[leg] + 0.3 * (stops[leg] - starts[leg]), stops[leg] + 4.0
        k, j = (imu.t >= begin) & (imu.t <= end), (truth.t >= begin) & (truth.t <= end)
        cut = ImuSeries(imu.t[k], imu.accel[k], imu.gyro[k] + np.radians(gyro_bias_dps),
                        accel_range=imu.accel_range, gyro_range=imu.gyro_range)
        leg_truth = GroundTruth(truth.t[j], truth.xy[j] - truth.xy[j][0], truth.speed[j], truth.yaw[j])
        path, counters = planar_strapdown_smoothed(cut, EstimatorConfig(initial_speed=float(leg_truth.speed[0])))
        assert counters['segments'] == 1
        scores.append((score_path(path, leg_truth, 10.0)[0], leg_truth.distance))
    return scores


def test_a_lever_arm_given_exactly_is_smoothed_too():
    """``nhc.lever_arm_sigma_m: 0`` takes the sensor's place as given: both passes hold that state exact,
    and the combination solved a singular system (numpy.linalg.LinAlgError) on every segment."""
    imu, truth, _ = two_legs()
    config = EstimatorConfig()
    config.nhc.lever_arm_sigma_m = 0.0
    smoothed, counters = planar_strapdown_smoothed(imu, config)
    score, _ = score_path(smoothed, truth, 10.0)
    assert counters['segments'] == 2
    assert abs(score.distance_error_pct) <= 2.0


def test_a_drive_that_starts_moving_is_run_again_knowing_the_bias_its_first_stop_shows():
    """An uncalibrated gyro (0.8 deg/s about the level axes) and a drive that starts moving: the forward pass
    learns the bias while driving and keeps the tilt it gathered meanwhile; the smoother runs it once more
    knowing the bias from the first stop. Without that second run: 2.0, 5.1 and 1.2 % on these three legs."""
    errors = [abs(score.distance_error_pct) for score, _ in _moving_start_legs([0.8, -0.8, 0.2])]
    assert np.mean(errors) < 1.5


def test_the_second_run_knows_the_stop_s_bias_about_the_vertical_too():
    """The same legs with 1.5 deg/s about the vertical: the bias the second run is told is the stop's about every
    axis, as the backward pass calibrates on that stop. When the vertical's was the first run's, learnt while
    driving (and sure of itself), the two passes disagreed on it and their combination bent the third leg's
    path: 80 m from its end at 1 deg/s, 100 m at 2 deg/s (now 4)."""
    for score, distance in _moving_start_legs([0.8, -0.8, 1.5]):
        assert abs(score.distance_error_pct) < 2.0
        assert score.end_error_m < 0.05 * distance


def test_the_worker_process_smooths_exactly_as_in_process():
    imu, _, _ = two_legs()
    worker = SmootherWorker(EstimatorConfig())
    live = []
    try:
        for i in range(len(imu)):
            worker.add(imu.t[i], imu.accel[i], imu.gyro[i])
            live += worker.results()
        live += worker.finish(timeout_s=300.0)  # the worker is niced: on a busy machine it runs last
    finally:
        worker.close()
    offline = smooth_samples(imu.t, imu.accel, imu.gyro, EstimatorConfig()).segments
    assert len(live) == len(offline) >= 2
    for a, b in zip(live, offline):
        np.testing.assert_array_equal(a.t, b.t)
        np.testing.assert_array_equal(a.xy, b.xy)


@pytest.mark.parametrize('start', ['still', 'moving'])
def test_the_batch_path_smooths_exactly_as_sample_by_sample(start):
    """``smooth_samples`` runs the compiled loop over the whole recording (``StopSmoother.add_many``) and goes
    back to Python for a bad sample, a gap, a segment too long without a stop, a moving start's learning:
    its path is, to the bit, that of ``add`` sample by sample."""
    imu, _, _ = two_legs()
    t, accel, gyro = imu.t.copy(), imu.accel.copy(), imu.gyro.copy()
    config = EstimatorConfig()
    config.smoothing.max_segment_s = 30.0
    if start == 'moving':  # from the middle of the first leg
        k = int(np.searchsorted(t, 20.0))
        t, accel, gyro = t[k:], accel[k:], gyro[k:]
        config.initial_speed = 5.0
    accel[1500] = np.nan
    t[2500:] += 0.5
    batch = smooth_samples(t, accel, gyro, config).segments
    live = StopSmoother(config)
    for i in range(t.size):
        live.add(float(t[i]), accel[i], gyro[i])
    live.finish()
    assert len(batch) == len(live.segments) >= 2
    for a, b in zip(batch, live.segments):
        np.testing.assert_array_equal(a.t, b.t)
        np.testing.assert_array_equal(a.xy, b.xy)


def test_a_dead_worker_process_holds_nothing_up():
    imu, _ = simulate(2, rate_hz=50.0)
    worker = SmootherWorker(EstimatorConfig())
    worker._process.kill()
    worker._process.join(timeout=10)
    assert not worker.alive
    for i in range(2000):  # more than the pipe holds
        worker.add(imu.t[i], imu.accel[i], imu.gyro[i])
    assert worker.results() == []
    assert worker.finish(timeout_s=5.0) == []
    worker.add(imu.t[0], imu.accel[0], imu.gyro[0])  # after close: dropped, no error
    worker.flush()


def test_ctrl_c_leaves_the_worker_to_finish_the_last_segment():
    """Ctrl-C reaches the whole process group; the worker ignores it, so the node can still ask it
    for the drive's last segment on the way out."""
    import os
    import signal
    import time

    imu, _ = simulate(2, rate_hz=50.0)
    worker = SmootherWorker(EstimatorConfig())
    try:
        for i in range(len(imu)):
            worker.add(imu.t[i], imu.accel[i], imu.gyro[i])
        worker.flush()
        status = f'/proc/{worker._process.pid}/status'

        def ignored() -> int:
            with open(status) as f:
                return int(next(line for line in f if line.startswith('SigIgn:')).split()[1], 16)

        deadline = time.monotonic() + 30.0
        while not ignored() & (1 << (signal.SIGINT - 1)) and time.monotonic() < deadline:
            time.sleep(0.05)  # the spawned process is still starting
        os.kill(worker._process.pid, signal.SIGINT)
        time.sleep(0.5)
        assert worker.alive
        segments = worker.results() + worker.finish()
    finally:
        worker.close()
    assert segments and segments[-1].t[-1] == pytest.approx(imu.t[-1])


def test_new_settings_reach_the_running_filter():
    smoother = StopSmoother(EstimatorConfig())
    detector_config = smoother.forward.still_detector.config
    changed = EstimatorConfig()
    changed.still.window_s = 0.5
    changed.smoothing.nhc_vertical_sigma = 2.0
    smoother.reconfigure(changed)
    assert detector_config.window_s == 0.5
    assert smoother.forward.config.nhc.vertical_sigma == pytest.approx(2.0)


def test_a_recording_that_ends_moving_is_still_smoothed():
    imu, truth = simulate(2)
    moving = ImuSeries(imu.t[:3000], imu.accel[:3000], imu.gyro[:3000])
    smoother = smooth_samples(moving.t, moving.accel, moving.gyro, EstimatorConfig())
    last = smoother.segments[-1]
    assert not last.ends_at_stop
    assert np.concatenate([s.t for s in smoother.segments]).size == 3000
    assert np.hypot(*last.velocity[-1]) > 5.0


def test_a_long_drive_without_a_stop_is_let_go_forward_only():
    """smoothing.max_segment_s caps what the smoother holds: past it with no stop, the segment goes as
    the forward pass alone and the next one starts (memory stays flat, however long the drive)."""
    imu, truth, stops = two_legs()
    config = EstimatorConfig()
    config.smoothing.max_segment_s = 12.0
    smoother = StopSmoother(config)
    held = 0
    for i in range(len(imu)):
        smoother.add(imu.t[i], imu.accel[i], imu.gyro[i])
        held = max(held, smoother._rows.n)
    smoother.finish()
    assert held <= 12.0 * imu.rate_hz * 1.05
    assert not all(s.ends_at_stop for s in smoother.segments)
    t = np.concatenate([s.t for s in smoother.segments])
    assert t.size == len(imu) and np.all(np.diff(t) > 0)
    uncapped = smooth_samples(imu.t, imu.accel, imu.gyro, EstimatorConfig())
    assert len(uncapped.segments) < len(smoother.segments)


def test_a_vehicle_parked_past_the_cap_closes_its_segment_at_the_stop():
    """A stop longer than smoothing.max_segment_s (parked with the logger on): the segment closes at the
    stop, smoothed, and the rest of the stop starts the next, so the rows held stay bounded; the path and
    the distance are those of the uncapped smoother."""
    imu, truth, stops = two_legs()
    first_stop = imu.t <= stops[0] + 4.0
    leg = ImuSeries(imu.t[first_stop], imu.accel[first_stop], imu.gyro[first_stop])
    # parked 40 s: the stop's own last 3 s of samples, again and again
    standing = leg.t >= leg.t[-1] - 3.0
    repeats = 14
    period = float(leg.t[-1] - leg.t[standing][0]) + float(np.median(np.diff(leg.t)))
    t = np.concatenate([leg.t] + [leg.t[standing] + period * (k + 1) for k in range(repeats)])
    accel = np.concatenate([leg.accel] + [leg.accel[standing]] * repeats)
    gyro = np.concatenate([leg.gyro] + [leg.gyro[standing]] * repeats)
    config = EstimatorConfig()
    config.smoothing.max_segment_s = 70.0  # past the first leg's drive, inside its stop
    smoother = StopSmoother(config)
    held = 0
    for i in range(t.size):
        smoother.add(t[i], accel[i], gyro[i])
        held = max(held, smoother._rows.n)
    smoother.finish()
    assert held <= 70.0 * leg.rate_hz * 1.05 < t.size
    assert smoother.segments[0].ends_at_stop and smoother.segments[0].t[-1] < t[-1] - 10.0
    uncapped = smooth_samples(t, accel, gyro, EstimatorConfig())
    assert len(uncapped.segments) < len(smoother.segments)
    assert sum(s.distance for s in smoother.segments) == pytest.approx(
        sum(s.distance for s in uncapped.segments), rel=1e-3)
    np.testing.assert_allclose(smoother.segments[-1].xy[-1], uncapped.segments[-1].xy[-1], atol=0.05)


def test_a_faulty_pass_lends_the_combination_no_extrapolation():
    """Two passes whose shared states disagree on tilt, with a strong velocity-tilt correlation: the full
    combination lands outside both velocities. Where a pass is faulty only the velocities are combined, and
    the result lies between them; where both are healthy the full combination stands."""
    from imu_velocity.error_state import SHARED_SIZE, SHARED_TIME_REVERSAL
    from imu_velocity.pass_fusion import BackwardPass, combine

    m = SHARED_SIZE
    c_f = np.eye(m) * 0.01
    c_f[0, 0] = 25.0
    c_f[0, 3] = c_f[3, 0] = 0.45  # the forward pass's velocity error follows its tilt error (correlation 0.9)
    c_b = np.eye(m) * 0.01
    c_b[0, 0], c_b[3, 3] = 25.0, 1e-4  # the backward pass knows the tilt well, the velocity loosely
    q_f, q_b = np.zeros((2, m)), np.zeros((2, m))
    q_f[:, 0], q_b[:, 0] = 3.0, 0.7
    q_b[:, 3] = 0.2
    flip = SHARED_TIME_REVERSAL
    backward = BackwardPass(q_b * flip, np.stack([c_b * np.outer(flip, flip)] * 2), True, {}, np.array([False, False]))
    fused = combine(q_f, np.stack([c_f, c_f]), backward, True, np.array([False, True]))
    assert not 0.7 <= fused[0, 0] <= 3.0  # healthy: the full combination, outside both
    assert 0.7 <= fused[1, 0] <= 3.0


def stop_found(forward_still_from: float) -> float:
    """When the stop finder has a stop begin, fed 5 s of driving, then 6 s the samples alone show as one still
    stretch (steady braking looks so on a noisy sensor), of which the forward pass says standing only from
    ``forward_still_from`` on (NaN: no stop found)."""
    from imu_velocity.filter_core import R_STILL, R_T, R_VB, ROW_SIZE
    from imu_velocity.filter_layout import pack_config
    from imu_velocity.error_state import SHARED_SIZE
    from imu_velocity.stop_finder import SEG_STOP0, SHARE_SIZE, new_segmenter, segment_step_in, start_segment
    from imu_velocity.strapdown import StrapdownEstimator

    config = EstimatorConfig()
    estimator = StrapdownEstimator(config, smoother_pass=True)
    seg = new_segmenter()
    start_segment(seg, np.nan)
    rng = np.random.default_rng(2)
    shared, covariance, flags = np.empty(SHARED_SIZE), np.empty((SHARED_SIZE, SHARED_SIZE)), np.empty(SHARE_SIZE)
    for t in np.arange(0.0, 11.0, 0.01):
        driving = t < 5.0
        accel = np.array([2.0 * (-1) ** int(t / 0.5) if driving else 0.0, 0.0, 9.81]) + rng.normal(0, 0.01, 3)
        row = np.full(ROW_SIZE, 0.0)
        row[R_T], row[R_VB] = t, 5.0 if driving else 0.0
        row[R_STILL] = 1.0 if t >= forward_still_from else 0.0
        segment_step_in(*estimator._arena, seg, pack_config(config), config.smoothing.stop_duration_s,
                        config.smoothing.max_segment_s, float(t), accel, np.zeros(3), row, shared, covariance, flags)
    return float(seg[SEG_STOP0])


def test_a_stop_begins_where_the_forward_pass_agrees_it_stands():
    """Steady braking before the halt is one still stretch to the samples of a noisy sensor: the stop (which the
    backward pass calibrates on) begins where the forward pass, knowing its speed and tilt, says standing, and
    needs the still start's calibration time of it."""
    assert np.isnan(stop_found(10.5))  # the forward pass agrees for 0.5 s: no stop to calibrate on
    assert stop_found(8.0) == pytest.approx(8.0, abs=0.011)
    assert stop_found(5.0) > 5.0  # the samples' stretch starts after the driving's last block
