"""Strapdown error-state EKF for a ground vehicle with an IMU alone.

The multi-dimensional filter the thesis asks for. Nominal state: position
and velocity in the odometry (world, z up) frame, the sensor attitude, the
accelerometer and gyro biases and the sensor's mounting rotation in the
vehicle. The 19 error states (:mod:`imu_velocity.error_state`) are ``[dp, dv, dtheta, dba, dbg, dmount,
dlever]``, the last the sensor's distance ahead of the vehicle's rear axle (the point that does not
slide sideways).

What keeps velocity honest without aiding (after Brossard et al., AI-IMU
and RINS-W, minus the learned parts):

- still-start calibration: gyro bias, accel bias along gravity, tilt;
- gravity removed through the tracked attitude (tilt and road slope);
- zero-velocity and zero-rate updates while a windowed detector says still;
- the non-holonomic constraint: no sideways or vertical vehicle velocity,
  de-weighted rather than dropped past its gate;
- Mahalanobis gating of the other updates, spike clipping and saturation
  counts, a clipped sample widening the velocity covariance.

:meth:`StrapdownEstimator.shared_state` is what the stop-by-stop smoother
combines from a forward and a time-reversed pass (``smoothing``).

The per-sample path is compiled (:mod:`imu_velocity.filter_core`, over the
arrays of :mod:`imu_velocity.filter_layout`); this class is its Python face:
the calibration, the re-initialisations, the output. Nothing here imports
ROS: the node and the offline tool drive :meth:`StrapdownEstimator.update`
(or :meth:`StrapdownEstimator.run`, a whole recording at once) with the same
samples and get the same result.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .calibration import RunningMoments, StillStretch
from .config import EstimatorConfig
from .error_state import BG, N_ERR, P, SHARED_SIZE, V, initial_covariance, shared_covariance, shared_state
from .estimate import Estimate, FilterCounters, estimate_row
from .filter_core import DONE, LEARN, NEEDS_PYTHON, NEW_FLOOR, ROW_SIZE, correct_in, has_room_in
from .filter_loop import run_in
from .stop_finder import CLOSE_AT_STOP, CLOSE_LONG
from .filter_layout import (COUNTER_NAMES, GATED_NAMES, K_BAD_VALUES, K_CALIBRATING, K_FLOOR_UPDATES, K_GATED,
                            K_NONPOSITIVE_DT, K_REINITIALISATIONS, K_SAMPLES, K_SPEED_UPDATES, U_SPEED,
                            X_ACCEL_DENSITY, X_DRIVING_SIGN, X_GYRO_DENSITY, X_HAS_FLOOR, X_INITIALISED, X_LAST_NHC,
                            X_LAST_STILL, X_LEVER, X_MOUNT_ALIGNED, X_MOUNT_SLACK_DEG, X_SMOOTHER_PASS,
                            X_STARTED_STILL, X_T, array_field, arrays_view, backing_speed_of, hold_backing_speed,
                            new_arena, pack_config, regrown, scalar_field, turn_tolerance_in)
from .health import FilterHealth
from .measurements import forward_speed
from .noise_adaptation import MovingStartLearner, still_start_densities
from .recovery import REINIT_BEYOND_DOUBT, REINIT_STANDING, FaultRecovery, quietest_driving
from .rollback import clear as clear_rollback
from .rotation import rot_z, tilt_from_gravity, yaw_of
from .standstill import NoiseFloor, StillDetector
from .still_start import StillStart
from .strapdown_kernels import all_finite, odometry
from .types import GRAVITY

__all__ = ['N_ERR', 'Estimate', 'StrapdownEstimator', 'estimate_row']

_NO_SHARING = (np.full(0, -1, dtype=np.int64), np.zeros((0, SHARED_SIZE)), np.zeros((0, SHARED_SIZE, SHARED_SIZE)),
               np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64), np.zeros(0), 0.0, 0.0)
""":func:`~imu_velocity.filter_loop.run_in`'s arguments for keeping no shared state and finding no stops"""
UNKNOWN_POSE_VARIANCE = 1e-6
"""m², rad²: the pose variance before the filter starts (the odometry frame starts at the vehicle)"""


class StrapdownEstimator:
    """Sample-by-sample estimator; public ``x`` (nominal pieces), ``P``; per-call ``dt`` from stamps.

    ``p``, ``v``, ``R``, ``ba``, ``bg``, ``mount``, ``P`` are views of the compiled path's arrays: change them
    in place or assign them whole."""

    def __init__(self, config: EstimatorConfig | None = None, time_reversed: bool = False,
                 smoother_pass: bool = False) -> None:
        self.config = config or EstimatorConfig()
        self.smoother_pass = smoother_pass
        """one of the smoother's passes: ``smoothing.cautious_reinit`` and ``smoothing.reverse_limit`` apply
        (:mod:`imu_velocity.recovery`)"""
        self.driving_sign = -1.0 if time_reversed else 1.0
        """+1, or -1 in a pass over the time-reversed samples (the vehicle then drives backwards)"""
        self.reset()

    # ------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget everything: the next samples calibrate again."""
        c = self.config
        self.still_detector = StillDetector(c.still)
        self._noise_floor: NoiseFloor | None = None
        self._arena = new_arena(16, 16, max(c.health.nis_window + 1, 16))
        self._views()
        s = self.arrays.scalars
        s[X_DRIVING_SIGN] = self.driving_sign
        s[X_SMOOTHER_PASS] = self.smoother_pass
        s[X_LAST_NHC] = -math.inf
        s[X_LEVER] = c.nhc.lever_arm_m
        self.level = np.eye(3)
        self._still_start = StillStart(c)
        self._learner = MovingStartLearner(c, lambda start: quietest_driving(self.arrays, self._cfg, start))
        self._moving_start: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._clipped = np.empty(3)

    def _views(self) -> None:
        """The state's parts (``arrays``) and the Python views of it, on the current arena."""
        c = self.config
        a = self.arrays = arrays_view(*self._arena)
        d = self.still_detector
        d.times, d.rows, d.sums, d.head_count = a.detector_times, a.detector_rows, a.detector_sums, a.detector_head_count
        self.health = FilterHealth(c.health, a.scalars, a.nis, a.nis_head_count)
        self.recovery = FaultRecovery(c, a)
        self.recovery.standing.floor = self.recovery.beyond_doubt.floor = self._noise_floor

    p = array_field('p', 'position, odom frame, m')
    v = array_field('v', 'velocity, odom frame, m/s')
    R = array_field('R', 'attitude: world from sensor')
    ba = array_field('ba', 'accelerometer bias, m/s²')
    bg = array_field('bg', 'gyro bias, rad/s')
    mount = array_field('mount', 'vehicle-from-sensor rotation')
    P = array_field('P', 'error-state covariance (:mod:`imu_velocity.error_state`)')
    gyro_sample_var = array_field('gyro_sample_var', "the gyro's per-sample variance while standing")
    lever = scalar_field(X_LEVER, 'how far the sensor sits ahead of the rear axle, m')
    initialised = scalar_field(X_INITIALISED, 'whether the filter runs (its calibration is done)', bool)
    started_still = scalar_field(X_STARTED_STILL, 'whether the filter started from a still-start calibration',
                                     bool)
    accel_density = scalar_field(X_ACCEL_DENSITY, 'the accelerometer noise density learnt from the data')
    gyro_density = scalar_field(X_GYRO_DENSITY, 'the gyro noise density learnt from the data')
    _last_still = scalar_field(X_LAST_STILL, 'whether the last sample was taken for standing', bool)

    @property
    def t(self) -> float | None:
        t = float(self.arrays.scalars[X_T])
        return None if math.isnan(t) else t

    @t.setter
    def t(self, value: float | None) -> None:
        self.arrays.scalars[X_T] = math.nan if value is None else value

    @property
    def noise_floor(self) -> NoiseFloor | None:
        """what the still start showed (None until then, or with no still start)"""
        return self._noise_floor

    @noise_floor.setter
    def noise_floor(self, floor: NoiseFloor | None) -> None:
        self._noise_floor = floor
        self.still_detector.floor = floor
        self.recovery.standing.floor = self.recovery.beyond_doubt.floor = floor
        self.arrays.scalars[X_HAS_FLOOR] = floor is not None
        if floor is not None:
            self.arrays.floor[:] = floor.packed

    @property
    def counters(self) -> FilterCounters:
        counts = self.arrays.counts
        out = FilterCounters(*(int(n) for n in counts[:len(COUNTER_NAMES)]))
        out.gated = {name: int(counts[K_GATED + i]) for i, name in enumerate(GATED_NAMES)}
        return out

    def _count(self, index: int) -> None:
        self.arrays.counts[index] += 1

    @property
    def speed(self) -> float:
        """|v|, m/s."""
        return math.sqrt(self.v.dot(self.v))

    @property
    def turn_tolerance(self) -> float:
        """The mean bias-corrected rate below which a stretch of samples is not a turn, rad/s:
        ``still.gyro_rate`` and three stds of the gyro bias's doubt. A filter that has not stood still keeps
        its prior doubt: what it learns of the bias while driving, it learns with the tilt it gathered."""
        return float(turn_tolerance_in(*self._arena, self.config.still.gyro_rate))

    @property
    def vehicle_from_sensor(self) -> np.ndarray:
        return self.mount

    @property
    def backing_speed(self) -> float:
        """How fast the filter has the vehicle drive backwards (``driving_sign`` applied), m/s."""
        return float(backing_speed_of(self.arrays))

    def hold_backing_speed(self, limit: float) -> None:
        """Take the velocity's backwards part down to ``limit`` (the rest of it stays)."""
        hold_backing_speed(self.arrays, float(limit))

    @property
    def mount_yaw(self) -> float:
        """Yaw of the sensor x axis in the vehicle frame (REP-103, counter-clockwise positive), rad."""
        return yaw_of(self.mount @ self.level.T)

    def _initialise(self, t: float, accel_mean: np.ndarray, gyro_mean: np.ndarray, still: bool,
                    gyro_var: np.ndarray | None = None, samples: int = 1) -> None:
        c = self.config
        density_var = c.noise.gyro_noise_density**2 * 100.0
        self.gyro_sample_var = gyro_var if gyro_var is not None else np.full(3, density_var)
        self.R = tilt_from_gravity(accel_mean)
        self.level = self.R.copy()
        self.mount = self.R.copy()
        norm = float(np.linalg.norm(accel_mean))
        if still and c.calibration.enabled:
            self.bg = gyro_mean
            self.ba = accel_mean / norm * (norm - GRAVITY)
        self.v = np.array([0.0 if still else c.initial_speed, 0.0, 0.0])
        self.lever = c.nhc.lever_arm_m
        self.P = initial_covariance(c, still, self.gyro_sample_var, samples, accel_mean, self.R)
        self.t = t
        self.initialised = True
        self.started_still = still and c.calibration.enabled
        self._last_still = self.started_still
        self.arrays.scalars[X_MOUNT_ALIGNED] = self.arrays.scalars[X_MOUNT_SLACK_DEG] = 0.0
        self.recovery.restart()
        self.health.reset()

    # ------------------------------------------------------------ input

    def update(self, t: float, accel: np.ndarray, gyro: np.ndarray, known_still: bool = False) -> Estimate | None:
        """Process one sample; returns its estimate, or None when the sample was rejected.

        ``known_still``: the vehicle is known to stand at this sample (say, another pass over the
        recording detected it), whatever this filter's own detector makes of it.
        """
        accel = np.asarray(accel, dtype=float)
        gyro = np.asarray(gyro, dtype=float)
        if not self._accepts(t, accel, gyro):
            return None
        if not self.initialised:
            self._count(K_SAMPLES)
            return self._calibrate(t, accel, gyro)
        return self._advance(t, accel, gyro, known_still)

    def _accepts(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> bool:
        """Whether a sample is usable (finite, later than the last); counts it if not."""
        if not (math.isfinite(t) and all_finite(accel, gyro)):
            self._count(K_BAD_VALUES)
            return False
        if self.t is not None and t <= self.t:
            self._count(K_NONPOSITIVE_DT)
            return False
        return True

    def _advance(self, t: float, accel: np.ndarray, gyro: np.ndarray, known_still: bool = False,
                 counted: bool = False) -> Estimate:
        """One accepted sample through the running filter (the compiled loop, over this one sample; it counts
        the sample unless it was ``counted`` already)."""
        self._cfg = pack_config(self.config)
        self._make_room()
        one = np.full((1, ROW_SIZE), np.nan)
        _, code = run_in(*self._arena, self._cfg, np.array([t], dtype=float), accel.reshape(1, 3),
                         gyro.reshape(1, 3), np.array([known_still]), 0, one, self._clipped, *_NO_SHARING)
        if counted:
            self.arrays.counts[K_SAMPLES] -= 1
        self._finish(code, t, self._clipped, gyro)
        return self._estimate(gyro)

    def _make_room(self) -> None:
        """Room in the rings for one more sample (they double when full)."""
        if has_room_in(*self._arena, self._cfg):
            return
        a = self.arrays
        capacities = [a.detector_times.size, a.rollback_times.size, a.nis.shape[0]]
        for i, (used, size) in enumerate(((a.detector_head_count[1], capacities[0]),
                                          (a.rollback_head_count[1], capacities[1]))):
            if used >= size:
                capacities[i] = 2 * size
        capacities[2] = max(capacities[2], self.config.health.nis_window + 1)
        self._arena = regrown(*self._arena, tuple(capacities))
        self._views()

    def _finish(self, code: int, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
        """What the compiled path left to Python of a sample (``accel``: as the filter took it)."""
        if code == REINIT_BEYOND_DOUBT:
            self.reinitialise(t, self.recovery.beyond_doubt)
            self.recovery.standing.reset()
        elif code == REINIT_STANDING:
            self.reinitialise(t, self.recovery.standing)
            self.recovery.beyond_doubt.reset()
        elif code == LEARN:
            self._learn_from_a_moving_start(t, accel.copy(), gyro)
        elif code == NEW_FLOOR:
            self._take_the_stop_s_floor()

    def run(self, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, known_still: np.ndarray | None = None,
            share_at: np.ndarray | None = None) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A whole recording through :meth:`update`, compiled where it can be: one row per sample of
        :mod:`imu_velocity.filter_core`'s ``R_*`` layout (t NaN where the sample was rejected). With
        ``share_at`` (sample indices, increasing), also the :meth:`shared_state` and its covariance after each of
        those samples (NaN where it was rejected or calibrating)."""
        n = len(t)
        share_slot = np.full(n, -1, dtype=np.int64)
        wanted = np.zeros(0, dtype=np.int64) if share_at is None else np.asarray(share_at, dtype=np.int64)
        share_slot[wanted] = np.arange(wanted.size)
        shared = np.full((wanted.size, SHARED_SIZE), np.nan)
        shared_cov = np.full((wanted.size, SHARED_SIZE, SHARED_SIZE), np.nan)
        t = np.ascontiguousarray(t, dtype=float)
        accel = np.ascontiguousarray(accel, dtype=float)
        gyro = np.ascontiguousarray(gyro, dtype=float)
        known = np.zeros(n, dtype=bool) if known_still is None else np.ascontiguousarray(known_still, dtype=bool)
        out = np.full((n, ROW_SIZE), np.nan)

        def taken_by_python(i: int, e: Estimate | None) -> None:
            if e is not None:
                estimate_row(e, out[i])
                if share_slot[i] >= 0 and not e.calibrating:
                    shared[share_slot[i]], shared_cov[share_slot[i]] = self.shared_state()

        self.drive(t, accel, gyro, known, out, (share_slot, shared, shared_cov, *_NO_SHARING[3:]), taken_by_python)
        return out if share_at is None else (out, shared, shared_cov)

    def drive(self, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, known_still: np.ndarray, out: np.ndarray,
              sharing: tuple, taken_by_python: Callable[[int, Estimate | None], None],
              segment_ends: Callable[[int, int], None] | None = None) -> None:
        """The compiled loop (:func:`imu_velocity.filter_loop.run_in`, its kept-state and stop-finder arguments
        ``sharing``) over these samples, each estimate into its row of ``out``. A sample the loop leaves to
        Python goes through :meth:`update` (or is finished) and then to ``taken_by_python(i, its estimate or
        None)``; one that ends a smoothed segment to ``segment_ends(i, event)``."""
        i = 0
        while i < len(t):
            self._cfg = pack_config(self.config)
            i, code = run_in(*self._arena, self._cfg, t, accel, gyro, known_still, i, out, self._clipped, *sharing)
            if code == DONE:
                break
            if code in (CLOSE_AT_STOP, CLOSE_LONG):
                segment_ends(i, code)
            elif code == NEEDS_PYTHON:
                taken_by_python(i, self.update(float(t[i]), accel[i], gyro[i], bool(known_still[i])))
            else:
                self._finish(code, float(t[i]), self._clipped, gyro[i])
                taken_by_python(i, self._estimate(gyro[i]))
            i += 1

    def _learn_from_a_moving_start(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
        """A start that was not still learns its noise and its floor later (:class:`MovingStartLearner`)."""
        learner = self._learner
        learner.add(t, accel, gyro, self.speed, self.health.fault is not None)
        if learner.accel_density is not None:
            self.accel_density = max(self.accel_density, learner.accel_density)
        if learner.floor is not None:
            self.noise_floor = learner.floor

    def _take_the_stop_s_floor(self) -> None:
        """A standstill shakes more than the floor allows (:mod:`imu_velocity.floor_tracking`): its floor is the
        filter's from here on, and the noise it shows raises the filter's, as a still start's does."""
        c = self.config
        stop = StillStretch(c.still, start=True, state=self.arrays.relearn)
        self.noise_floor = floor = stop.noise_floor()
        if c.noise.adapt_from_still_start:
            accel, gyro = still_start_densities(stop.stretch, floor, c.noise)
            self.accel_density, self.gyro_density = max(self.accel_density, accel), max(self.gyro_density, gyro)
        self.gyro_sample_var = np.maximum(stop.stretch.var[3:6], c.noise.gyro_noise_density**2 * 100.0)
        stop.reset()
        self._count(K_FLOOR_UPDATES)

    def take_gyro_bias(self, bias: np.ndarray, covariance: np.ndarray) -> None:
        """The gyro bias is known (say, from a stop later in the recording), to ``covariance`` (rad/s)^2."""
        self.bg = np.asarray(bias, dtype=float)
        self.P[BG, :] = 0.0
        self.P[:, BG] = 0.0
        self.P[BG, BG] = covariance

    def restart_moving(self) -> None:
        """Restart the odometry here while moving: the pose goes back to the origin (facing where the
        vehicle faces) and the speed becomes unknown (its covariance widened as on a fault: the next
        standstill settles it); what the filter knows of attitude, biases, mount and lever arm stays."""
        speed = self.speed
        self.p = np.zeros(3)
        self.P[P, :] = 0.0
        self.P[:, P] = 0.0
        self.P[P, P] = np.eye(3) * UNKNOWN_POSE_VARIANCE
        self.P[V, V] = np.diag(np.maximum(np.diag(self.P[V, V]), max(speed, 1.0) ** 2))
        self.health.reset()

    def reinitialise(self, t: float, finder: StillStretch) -> None:
        """Start again from a standstill, as from a still start, where the vehicle is and facing where it was."""
        if self.noise_floor is None:  # a start that was not still: this standstill shows the floor
            self.noise_floor = finder.noise_floor()
        position, heading = self.p.copy(), yaw_of(self.R)
        self._initialise_from(t, finder.stretch, still=True)
        self.R = rot_z(heading) @ self.R
        self.p = position
        finder.reset()
        # the samples before belong to the faulty state: no rollback may return to it
        clear_rollback(self.arrays)
        self._count(K_REINITIALISATIONS)

    @property
    def holds_still(self) -> bool:
        """Whether the sensor is so noisy that its still window had to grow (:class:`NoiseFloor`)."""
        return self.still_detector.window_s > self.config.still.window_s

    @property
    def late_window_s(self) -> float:
        """How late a standstill may end: the detector leaves 'still' up to a window late, and on a
        noisy sensor holds it a window more."""
        window = self.still_detector.window_s
        return 2.0 * window if window > self.config.still.window_s else window

    def update_speed(self, speed: float, sigma: float | None = None) -> bool:
        """Aiding: a measured forward speed of the vehicle (wheel speed, GNSS). Returns whether it was used."""
        if not self.initialised or not math.isfinite(speed):
            return False
        sigma = sigma if sigma is not None else self.config.aiding.speed_sigma
        innovation, h, r = forward_speed(self.R, self.v, self.mount, float(speed), float(sigma))
        self._cfg = pack_config(self.config)
        self._make_room()
        used = bool(correct_in(*self._arena, self._cfg, U_SPEED, innovation, h, r, False))
        if used:
            self._count(K_SPEED_UPDATES)
        return used

    # ------------------------------------------------------------ calibration

    def _calibrate(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> Estimate:
        c = self.config
        self._count(K_CALIBRATING)
        self.t = t
        if c.initial_speed > 0 or not c.calibration.enabled:
            return self._start_moving(t, accel, gyro)
        found = self._still_start.add(t, accel, gyro)
        if found is not None:
            if found.floor is not None:
                self.noise_floor = found.floor
            if found.densities is not None:
                self.accel_density, self.gyro_density = found.densities
            self._initialise_from(t, found.stats, found.still)
            # it stood at the start, and drives now
            self._last_still = self._last_still and not found.driven_off
        return self._estimate(gyro, calibrating=True)

    def _start_moving(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> Estimate:
        """A start already moving takes its tilt from the mean specific force of its first
        ``calibration.moving_tilt_s`` (a single sample of a vibrating car is degrees off), then runs those
        samples from the first; meanwhile the vehicle drives on at the initial speed."""
        held = self._moving_start
        held.append((t, accel, gyro))
        t0 = held[0][0]
        if t - t0 < self.config.calibration.moving_tilt_s:
            self.v = np.array([self.config.initial_speed, 0.0, 0.0])
            self.p = self.v * (t - t0)
            return self._estimate(gyro, calibrating=True)
        self._moving_start = []
        self.p = np.zeros(3)
        self._initialise(t0, np.mean([a for _, a, _ in held], axis=0), held[0][2], still=False)
        if len(held) == 1:
            return self._estimate(gyro, calibrating=True)
        for ti, ai, gi in held[1:]:
            estimate = self._advance(ti, ai, gi, counted=True)
        return estimate

    def _initialise_from(self, t: float, stats: RunningMoments, still: bool) -> None:
        """Start from the mean and spread of a stretch of samples (:class:`RunningMoments`)."""
        mean, var = stats.mean, stats.var
        self._initialise(t, mean[0:3], mean[3:6], still=still,
                         gyro_var=np.maximum(var[3:6], self.config.noise.gyro_noise_density**2 * 100.0),
                         samples=stats.n)

    # ------------------------------------------------------------ smoothing

    def shared_state(self) -> tuple[np.ndarray, np.ndarray]:
        """What the stop-by-stop smoother combines of a forward and a time-reversed pass, with its
        covariance (:func:`imu_velocity.error_state.shared_state`)."""
        q, j = self._shared_jacobian()
        covariance = np.empty((SHARED_SIZE, SHARED_SIZE))
        shared_covariance(j, self.P, covariance)
        return q, covariance

    def _shared_jacobian(self) -> tuple[np.ndarray, np.ndarray]:
        return shared_state(self.R, self.v, self.mount, self.ba, self.bg, self.lever)

    # ------------------------------------------------------------ output

    def _estimate(self, gyro: np.ndarray, calibrating: bool = False) -> Estimate:
        # the sensor slides sideways at yaw rate x lever arm in a turn, which base_link (the rear axle) does
        # not; none while standing or calibrating (the rate is then gyro noise)
        slide_arm = self.lever if self.initialised and not self._last_still else 0.0
        pose_cov, twist_cov, velocity_body, heading, yaw_rate = odometry(
            self.R, self.v, self.mount, self.P, gyro - self.bg, slide_arm,
            self.config.noise.gyro_noise_density**2 * 100.0)
        if not self.initialised:
            # calibrating (from the start, or after a reset): where the odometry frame starts is where the
            # vehicle is, but how fast it moves is not known until a still start says so
            pose_cov = np.eye(3) * UNKNOWN_POSE_VARIANCE
            twist_cov = np.diag([self.config.health.max_speed**2] * 3 + [self.config.still.gyro_rate**2])
        return Estimate(
            t=float(self.t),
            position=self.p.copy(),
            heading=heading,
            velocity_world=self.v.copy(),
            velocity_body=velocity_body,
            yaw_rate=yaw_rate,
            accel_body=self.arrays.accel_body.copy(),
            pose_covariance=pose_cov,
            twist_covariance=twist_cov,
            # while calibrating: still as far as the samples so far are one still stretch
            still=self._last_still or (calibrating and self._still_start.standing),
            calibrating=calibrating,
            fault=self.health.fault,
        )

