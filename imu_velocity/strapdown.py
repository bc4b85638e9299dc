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

Nothing here imports ROS: the node and the offline tool drive
:meth:`StrapdownEstimator.update` with the same samples and get the same
result.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import chdtri

from .calibration import RunningMoments, StillStretch
from .config import EstimatorConfig
from .error_state import (BA, BG, M, MOVING_START_GYRO_BIAS_SIGMA, N_ERR, P, TH, V, initial_covariance,
                          shared_state)
from .estimate import Estimate, FilterCounters
from .health import FilterHealth
from .measurements import forward_speed, non_holonomic, zero_rate, zero_velocity
from .noise_adaptation import MovingStartLearner
from .recovery import FaultRecovery
from .rollback import LateZuptRollback
from .rotation import rot_z, tilt_from_gravity, yaw_of
from .spike_gate import SpikeGate
from .standstill import NoiseFloor, StillDetector
from .still_start import StillStart
from .strapdown_kernels import (all_finite, apply_update, innovation_distance, odometry, propagate,
                                saturation_doubt)
from .types import GRAVITY

__all__ = ['N_ERR', 'Estimate', 'StrapdownEstimator']

GRAVITY_WORLD = np.array([0.0, 0.0, -GRAVITY])
UNKNOWN_POSE_VARIANCE = 1e-6
"""m², rad²: the pose variance before the filter starts (the odometry frame starts at the vehicle)"""


class StrapdownEstimator:
    """Sample-by-sample estimator; public ``x`` (nominal pieces), ``P``; per-call ``dt`` from stamps."""

    def __init__(self, config: EstimatorConfig | None = None, time_reversed: bool = False,
                 smoother_pass: bool = False, compiled: bool = True) -> None:
        self.config = config or EstimatorConfig()
        self.compiled = compiled
        """run the per-sample math compiled (:mod:`imu_velocity.strapdown_kernels`); uncompiled it is the
        reference the tests hold it to"""
        self._propagate = propagate if compiled else propagate.py_func
        self._innovation_distance = innovation_distance if compiled else innovation_distance.py_func
        self._apply_update = apply_update if compiled else apply_update.py_func
        self._odometry = odometry if compiled else odometry.py_func
        self._all_finite = all_finite if compiled else all_finite.py_func
        self._saturation_doubt = saturation_doubt if compiled else saturation_doubt.py_func
        self.smoother_pass = smoother_pass
        """one of the smoother's passes: ``smoothing.cautious_reinit`` and ``smoothing.reverse_limit`` apply
        (:class:`FaultRecovery`)"""
        self.driving_sign = -1.0 if time_reversed else 1.0
        """+1, or -1 in a pass over the time-reversed samples (the vehicle then drives backwards)"""
        c = self.config
        self.still_detector = StillDetector(c.still)
        self.spike_gate = SpikeGate(c.gating, compiled=compiled)
        self._gate_cache: dict[tuple[int, float], float] = {}
        self.reset()

    # ------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget everything: the next samples calibrate again."""
        self.initialised = False
        self.started_still = False
        """whether the filter started from a still-start calibration"""
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.R = np.eye(3)
        self.ba = np.zeros(3)
        self.bg = np.zeros(3)
        self.mount = np.eye(3)
        """vehicle-from-sensor rotation"""
        self.level = np.eye(3)
        self.lever = self.config.nhc.lever_arm_m
        """how far the sensor sits ahead of the rear axle, m"""
        self.gyro_sample_var = np.zeros(3)
        self.accel_density = 0.0
        self.gyro_density = 0.0
        self.noise_floor: NoiseFloor | None = None
        """what the still start showed (None until then, or with no still start)"""
        self.still_detector.floor = None
        self.P = np.zeros((N_ERR, N_ERR))
        self.t: float | None = None
        self.counters = FilterCounters()
        self._still_start = StillStart(self.config)
        self._learner = MovingStartLearner(self.config)
        self._moving_start: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._rejections: dict[str, int] = {}
        self._last_still = False
        self._moving_since: float | None = None
        self._last_nhc = -math.inf
        self._nhc_sum = np.zeros(3)
        self._nhc_count = 0
        self.rollback = LateZuptRollback()
        self._last_accel_body = np.zeros(3)
        self.still_detector.reset()
        self.spike_gate.reset()
        self.health = FilterHealth(self.config.health)
        self.recovery = FaultRecovery(self.config, smoother_pass=self.smoother_pass)

    @property
    def speed(self) -> float:
        """|v|, m/s (``v.dot(v)``: numpy's norm without its per-call checks, asked several times a sample)."""
        return math.sqrt(self.v.dot(self.v))

    @property
    def turn_tolerance(self) -> float:
        """The mean bias-corrected rate below which a stretch of samples is not a turn, rad/s:
        ``still.gyro_rate`` and three stds of the gyro bias's doubt. A filter that has not stood still keeps
        its prior doubt: what it learns of the bias while driving, it learns with the tilt it gathered."""
        doubt = float(np.trace(self.P[BG, BG])) if self.started_still else 3.0 * MOVING_START_GYRO_BIAS_SIGMA**2
        return self.config.still.gyro_rate + 3.0 * math.sqrt(max(doubt, 0.0))

    @property
    def vehicle_from_sensor(self) -> np.ndarray:
        return self.mount

    def _vehicle_velocity(self) -> np.ndarray:
        """The velocity in the vehicle frame (x forward), m/s."""
        return self.vehicle_from_sensor @ (self.R.T @ self.v)

    @property
    def backing_speed(self) -> float:
        """How fast the filter has the vehicle drive backwards (``driving_sign`` applied), m/s."""
        return -self.driving_sign * float(self._vehicle_velocity()[0])

    def hold_backing_speed(self, limit: float) -> None:
        """Take the velocity's backwards part down to ``limit`` (the rest of it stays)."""
        w = self._vehicle_velocity()
        w[0] = -self.driving_sign * min(self.backing_speed, limit)
        self.v = self.R @ (self.vehicle_from_sensor.T @ w)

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
            self.bg = gyro_mean.copy()
            self.ba = accel_mean / norm * (norm - GRAVITY)
        self.v = np.array([0.0 if still else c.initial_speed, 0.0, 0.0])
        self.lever = c.nhc.lever_arm_m
        self.P = initial_covariance(c, still, self.gyro_sample_var, samples, accel_mean, self.R)
        self.t = t
        self.initialised = True
        self.started_still = still and c.calibration.enabled
        self._last_still = self.started_still
        self.recovery.restart(self)

    # ------------------------------------------------------------ input

    def update(self, t: float, accel: np.ndarray, gyro: np.ndarray, known_still: bool = False) -> Estimate | None:
        """Process one sample; returns its estimate, or None when the sample was rejected.

        ``known_still``: the vehicle is known to stand at this sample (say, another pass over the
        recording detected it), whatever this filter's own detector makes of it.
        """
        c = self.config
        accel = np.asarray(accel, dtype=float)
        gyro = np.asarray(gyro, dtype=float)
        if not (math.isfinite(t) and self._all_finite(accel, gyro)):
            self.counters.bad_values += 1
            return None
        if self.t is not None and t <= self.t:
            self.counters.nonpositive_dt += 1
            return None
        self.counters.samples += 1
        if not self.initialised:
            return self._calibrate(t, accel, gyro)
        return self._advance(t, accel, gyro, known_still)

    def _advance(self, t: float, accel: np.ndarray, gyro: np.ndarray, known_still: bool = False) -> Estimate:
        """One accepted sample through the running filter."""
        c = self.config
        dt = t - self.t
        self.t = t
        if dt > c.max_dt:
            self.counters.gaps += 1
            self._inflate(dt)
            self.spike_gate.reset()
            self.still_detector.reset()
            return self._estimate(gyro)
        n = c.noise
        # per-axis std of what the sample may be missing, accel then gyro: a clipped reading hides
        # up to half the range again; a spike the gate cut hides what was cut
        doubt = np.zeros(6)
        if self._saturation_doubt(accel, gyro, n.accel_range, n.gyro_range, doubt):
            self.counters.saturated += 1
        accel, removed = self.spike_gate.apply(accel, dt)
        if removed is not None:
            self.counters.spikes_clipped += 1
            doubt[0:3] = np.maximum(doubt[0:3], np.abs(removed))
        self.rollback.remember(self, t, accel, gyro, doubt)
        self._step(t, accel, gyro, dt, doubt, known_still)
        if c.health.enabled:
            self.recovery.watch(self, t, accel, gyro)
        if self.noise_floor is None:
            self._learn_from_a_moving_start(t, accel, gyro)
        return self._estimate(gyro)

    def _learn_from_a_moving_start(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> None:
        """A start that was not still learns its noise and its floor later (:class:`MovingStartLearner`)."""
        learner = self._learner
        learner.add(t, accel, gyro, self.speed)
        if learner.accel_density is not None:
            self.accel_density = max(self.accel_density, learner.accel_density)
        if learner.floor is not None:
            self.noise_floor = self.still_detector.floor = learner.floor

    def take_gyro_bias(self, bias: np.ndarray, covariance: np.ndarray) -> None:
        """The gyro bias is known (say, from a stop later in the recording), to ``covariance`` (rad/s)^2."""
        self.bg = np.asarray(bias, dtype=float).copy()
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
            self.noise_floor = self.still_detector.floor = finder.noise_floor()
        position, heading = self.p.copy(), yaw_of(self.R)
        self._initialise_from(t, finder.stretch, still=True)
        self.R = rot_z(heading) @ self.R
        self.p = position
        finder.reset()
        # the samples before belong to the faulty state: no rollback may return to it
        self.rollback.clear()
        self.counters.reinitialisations += 1

    def _step(self, t: float, accel: np.ndarray, gyro: np.ndarray, dt: float, doubt: np.ndarray,
              known_still: bool = False) -> None:
        c = self.config
        self._predict(accel, gyro, dt, doubt)
        rate = gyro - self.bg
        speed = self.speed
        if self.rollback.replaying:
            still = False
        else:
            linear = accel - self.ba + self.R.T @ GRAVITY_WORLD
            still = self.still_detector.push(t, math.sqrt(accel.dot(accel)), rate, linear)
            # until its window fills (after the still start, after a gap) the detector holds its last word
            still = still if self.still_detector.full else self._last_still
            still = self._held(t, still)
            still = (still and speed < c.still.max_speed) or known_still
            if self._last_still and not still and c.zupt.enabled:
                self._last_still = False
                if self.rollback.undo(self):
                    self.counters.zupt_rollbacks += 1
                return
        self._last_still = still
        if still:
            self.counters.still += 1
            if c.zupt.enabled:
                self._zupt(gyro)
        elif c.nhc.enabled and speed > c.nhc.min_speed:
            # the body rocks on its suspension: constrain the mean body velocity over the period,
            # not the instantaneous one
            c_m = self.vehicle_from_sensor
            self._nhc_sum[0:2] += (c_m @ (self.R.T @ self.v))[1:3]
            self._nhc_sum[2] += (c_m @ rate)[2]
            self._nhc_count += 1
            if t - self._last_nhc >= c.nhc.period_s:
                self._last_nhc = t
                mean = self._nhc_sum / self._nhc_count
                self._nhc(mean[0:2], float(mean[2]))
                self._nhc_sum = np.zeros(3)
                self._nhc_count = 0

    @property
    def holds_still(self) -> bool:
        """Whether the sensor is so noisy that its still window had to grow (:class:`NoiseFloor`)."""
        return self.still_detector.window_s > self.config.still.window_s

    @property
    def late_window_s(self) -> float:
        """How late a standstill may end: the detector leaves 'still' up to a window late, and on a
        noisy sensor holds it a window more (:meth:`_held`)."""
        window = self.still_detector.window_s
        return 2.0 * window if window > self.config.still.window_s else window

    def _held(self, t: float, still: bool) -> bool:
        """On a noisy sensor a standstill ends only when the detector has said 'moving' for a whole
        window: one window mean of an idling engine's noise past its threshold is not a pull-away (the
        updates of a real one are undone, :class:`LateZuptRollback`)."""
        if still or not self._last_still or not self.holds_still:
            self._moving_since = None
            return still
        if self._moving_since is None:
            self._moving_since = t
        return t - self._moving_since < self.still_detector.window_s

    def _snapshot(self) -> tuple:
        """What :class:`LateZuptRollback` goes back to: the state the updates change."""
        return (self.p.copy(), self.v.copy(), self.R.copy(), self.ba.copy(), self.bg.copy(), self.mount.copy(),
                self.P.copy(), self._last_nhc, self.lever)

    def _restore(self, snap: tuple) -> None:
        self._nhc_sum = np.zeros(3)
        self._nhc_count = 0
        self.p, self.v, self.R, self.ba, self.bg, self.mount, self.P, self._last_nhc, self.lever = (
            snap[0].copy(), snap[1].copy(), snap[2].copy(), snap[3].copy(), snap[4].copy(), snap[5].copy(),
            snap[6].copy(), snap[7], snap[8])

    def update_speed(self, speed: float, sigma: float | None = None) -> bool:
        """Aiding: a measured forward speed of the vehicle (wheel speed, GNSS). Returns whether it was used."""
        if not self.initialised or not math.isfinite(speed):
            return False
        sigma = sigma if sigma is not None else self.config.aiding.speed_sigma
        used = self._correct('speed', *forward_speed(self.R, self.v, self.vehicle_from_sensor, speed, sigma))
        if used:
            self.counters.speed_updates += 1
        return used

    # ------------------------------------------------------------ calibration

    def _calibrate(self, t: float, accel: np.ndarray, gyro: np.ndarray) -> Estimate:
        c = self.config
        self.counters.calibrating += 1
        self.t = t
        if c.initial_speed > 0 or not c.calibration.enabled:
            return self._start_moving(t, accel, gyro)
        found = self._still_start.add(t, accel, gyro)
        if found is not None:
            if found.floor is not None:
                self.noise_floor = self.still_detector.floor = found.floor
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
            estimate = self._advance(ti, ai, gi)
        return estimate

    def _initialise_from(self, t: float, stats: RunningMoments, still: bool) -> None:
        """Start from the mean and spread of a stretch of samples (:class:`RunningMoments`)."""
        mean, var = stats.mean, stats.var
        self._initialise(t, mean[0:3], mean[3:6], still=still,
                         gyro_var=np.maximum(var[3:6], self.config.noise.gyro_noise_density**2 * 100.0),
                         samples=stats.n)

    # ------------------------------------------------------------ filter

    def _noise_q(self, dt: float) -> np.ndarray:
        n = self.config.noise
        q = np.zeros(N_ERR)
        q[V] = max(n.accel_noise_density, self.accel_density) ** 2 * dt
        q[TH] = max(n.gyro_noise_density, self.gyro_density) ** 2 * dt
        q[BA] = n.accel_bias_random_walk**2 * dt
        q[BG] = n.gyro_bias_random_walk**2 * dt
        q[M] = 1e-12 * dt
        return q

    def _inflate(self, dt: float) -> None:
        self.P[np.diag_indices(N_ERR)] += self._noise_q(dt)

    def _predict(self, accel: np.ndarray, gyro: np.ndarray, dt: float, doubt: np.ndarray) -> None:
        self._propagate(self.p, self.v, self.R, self.ba, self.bg, self.vehicle_from_sensor, self.P, accel, gyro,
                        dt, GRAVITY, self._noise_q(dt), doubt, self._last_accel_body)

    def _gate(self, dof: int) -> float:
        key = (dof, self.config.gating.chi2_probability)
        if key not in self._gate_cache:
            self._gate_cache[key] = float(chdtri(dof, 1.0 - key[1]))  # the chi-square quantile
        return self._gate_cache[key]

    def _correct(self, name: str, innovation: np.ndarray, h: np.ndarray, r: np.ndarray,
                 deweight: bool = False) -> bool:
        """One EKF update, gated on its Mahalanobis distance. Beyond the gate a measurement is
        rejected (and accepted again after ``max_consecutive_rejections`` in a row), or with
        ``deweight`` applied with its covariance scaled up to put it on the gate."""
        m = innovation.size
        p_ht, s_inv = np.empty((N_ERR, m)), np.empty((m, m))
        d2 = self._innovation_distance(self.P, h, r, innovation, p_ht, s_inv)
        g = self.config.gating
        if g.enabled:
            self.health.innovation(d2, m)
            gate = self._gate(m)
            if d2 > gate and deweight:
                self.counters.gated[name] += 1
                r = r * (d2 / gate)
                self._innovation_distance(self.P, h, r, innovation, p_ht, s_inv)
            elif d2 > gate:
                run = self._rejections.get(name, 0) + 1
                self._rejections[name] = run
                if run < g.max_consecutive_rejections:
                    self.counters.gated[name] += 1
                    return False
        self._rejections[name] = 0
        self.lever += self._apply_update(self.p, self.v, self.R, self.ba, self.bg, self.mount, self.P, h, r,
                                         innovation, p_ht, s_inv)
        return True

    def _zupt(self, gyro: np.ndarray) -> None:
        if self._correct('zupt', *zero_velocity(self.v, self.config.zupt.velocity_sigma)):
            self.counters.zupt_updates += 1
        self._correct('zaru', *zero_rate(gyro, self.bg, self.gyro_sample_var))

    def _nhc(self, mean_body_velocity: np.ndarray, yaw_rate: float) -> None:
        """Mean vehicle-frame (lateral, vertical) velocity and yaw rate over the last period."""
        measurement = non_holonomic(self.R, self.v, self.vehicle_from_sensor, self.lever, mean_body_velocity,
                                    yaw_rate, self.config.nhc)
        # a car cannot slide sideways or fly: an innovation past the gate means the filter is off,
        # and dropping the constraint would let it drift further, so it is weakened, not dropped
        if self._correct('nhc', *measurement, deweight=True):
            self.counters.nhc_updates += 1

    # ------------------------------------------------------------ smoothing

    def shared_state(self) -> tuple[np.ndarray, np.ndarray]:
        """What the stop-by-stop smoother combines of a forward and a time-reversed pass, with its
        covariance (:func:`imu_velocity.error_state.shared_state`)."""
        q, j = self._shared_jacobian()
        return q, j @ self.P @ j.T

    def _shared_jacobian(self) -> tuple[np.ndarray, np.ndarray]:
        return shared_state(self.R, self.v, self.vehicle_from_sensor, self.ba, self.bg)

    # ------------------------------------------------------------ output

    def _estimate(self, gyro: np.ndarray, calibrating: bool = False) -> Estimate:
        # the sensor slides sideways at yaw rate x lever arm in a turn, which base_link (the rear axle) does
        # not; none while standing or calibrating (the rate is then gyro noise)
        slide_arm = self.lever if self.initialised and not self._last_still else 0.0
        pose_cov, twist_cov, velocity_body, heading, yaw_rate = self._odometry(
            self.R, self.v, self.vehicle_from_sensor, self.P, gyro - self.bg, slide_arm,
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
            accel_body=self._last_accel_body.copy(),
            pose_covariance=pose_cov,
            twist_covariance=twist_cov,
            # while calibrating: still as far as the samples so far are one still stretch
            still=self._last_still or (calibrating and self._still_start.standing),
            calibrating=calibrating,
            fault=self.health.fault,
        )

