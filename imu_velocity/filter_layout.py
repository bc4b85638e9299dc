"""The strapdown filter's settings and state as flat arrays.

The filter's per-sample path is compiled (:mod:`imu_velocity.filter_core`); it reads its settings from
one packed vector (:func:`pack_config`, indices ``C_*``) and keeps its state in :class:`FilterArrays`,
which the Python around it (:class:`imu_velocity.strapdown.StrapdownEstimator` and the classes it is made
of) shares: their attributes are views of these arrays. ROS-free.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .config import EstimatorConfig, StillConfig
from .measurements import frame_velocities
from .standstill_kernels import FLOOR_SIZE, MOMENTS_SIZE, STILL_SIZE, STRETCH_SIZE, detector_window_s

__all__ = ['COUNTER_NAMES', 'FilterArrays', 'GATED_NAMES', 'SNAPSHOT_SIZE', 'array_field', 'arrays_view', 'new_arena',
           'pack_config', 'pack_still', 'regrown', 'scalar_field']

N_ERR = 19

# ------------------------------------------------------------ settings

(C_MAX_DT, C_ACCEL_DENSITY, C_GYRO_DENSITY, C_ACCEL_WALK, C_GYRO_WALK, C_ACCEL_RANGE, C_GYRO_RANGE,
 C_GATING, C_SPIKE_SIGMA, C_MAX_REJECTIONS, C_GATE1, C_GATE2, C_GATE3, C_GATE4,
 C_STILL, _S1, _S2, _S3, _S4, _S5, C_STILL_MAX_SPEED, C_HOLD_EXCESS, C_LOST_ENTRY, C_TRACK_FLOOR,
 C_ZUPT, C_ZUPT_SIGMA,
 C_NHC, C_NHC_LATERAL, C_NHC_VERTICAL, C_NHC_LEVEL_TILT_DEG, C_NHC_MOVING_LEVEL_TILT_DEG, C_NHC_MIN_SPEED,
 C_NHC_PERIOD, C_ALIGN_MOUNT,
 C_HEALTH, C_MAX_SPEED, C_MAX_REVERSE, C_MAX_MOUNT_SHIFT_DEG, C_MAX_BIAS_SHIFT_DPS, C_STANDSTILL_S,
 C_CLEAR_STANDSTILL_S, C_MIN_DRIVING_S, C_HEALTH_CAUTIOUS, C_NIS_WINDOW, C_MAX_MEAN_NIS,
 C_SMOOTHING_CAUTIOUS, C_REVERSE_LIMIT, C_CALIBRATION_S,
 C_SPIKE_FLOOR, C_SPIKE_MEAN_TAU, C_SPIKE_VAR_TAU, C_SPIKE_WARMUP, C_SIZE) = range(53)
C_STILL_END = C_STILL + STILL_SIZE

SPIKE_FLOOR = 1.5
"""m/s²: the spike gate's bound beyond its sigmas (:class:`imu_velocity.spike_gate.SpikeGate`)"""
SPIKE_MEAN_TAU_S = 0.1
SPIKE_VAR_TAU_S = 5.0
SPIKE_WARMUP_S = 1.0

_gates: dict[float, tuple[float, ...]] = {
    0.9999: (15.136705226623606, 18.420680743952584, 21.107513466160444, 23.512742444991076)}
"""The gates (chi-square quantiles for 1-4 degrees of freedom) by probability, as ``scipy.special.chdtri``
gives them (a test holds these to it): the default's are known, so a filter does not import scipy.special
for them (a quarter of a second of every ``compare`` and node start); another probability's are asked of
scipy on first use."""


def pack_still(c: StillConfig) -> np.ndarray:
    """The still settings as :mod:`imu_velocity.standstill_kernels` reads them."""
    return np.array([c.window_s, c.max_window_s, c.accel_std, c.gyro_rate, c.linear_accel, c.max_vibration])


def _chi2_gates(probability: float) -> tuple[float, ...]:
    if probability not in _gates:
        from scipy.special import chdtri

        _gates[probability] = tuple(float(chdtri(dof, 1.0 - probability)) for dof in (1, 2, 3, 4))
    return _gates[probability]


def pack_config(c: EstimatorConfig) -> np.ndarray:
    """Every setting the compiled path reads, at its ``C_*`` index (read again at every sample: a node's
    new parameter applies at once)."""
    n, g, s, z, h, a = c.noise, c.gating, c.still, c.zupt, c.nhc, c.health
    return np.array((c.max_dt, n.accel_noise_density, n.gyro_noise_density, n.accel_bias_random_walk,
                     n.gyro_bias_random_walk, n.accel_range, n.gyro_range,
                     g.enabled, g.spike_sigma, g.max_consecutive_rejections, *_chi2_gates(g.chi2_probability),
                     s.window_s, s.max_window_s, s.accel_std, s.gyro_rate, s.linear_accel, s.max_vibration, s.max_speed,
                     s.hold_excess, s.lost_entry, s.track_floor,
                     z.enabled, z.velocity_sigma,
                     h.enabled, h.lateral_sigma, h.vertical_sigma, h.level_tilt_sigma_deg,
                     h.moving_start_level_tilt_sigma_deg, h.min_speed, h.period_s, h.align_mount_yaw,
                     a.enabled, a.max_speed, a.max_reverse_speed, a.max_mount_shift_deg, a.max_gyro_bias_shift_dps,
                     a.standstill_s, a.clear_standstill_s, a.min_driving_s, a.cautious_reinit, a.nis_window,
                     a.max_mean_nis,
                     c.smoothing.cautious_reinit, c.smoothing.reverse_limit, c.calibration.duration_s,
                     SPIKE_FLOOR, SPIKE_MEAN_TAU_S, SPIKE_VAR_TAU_S, SPIKE_WARMUP_S), dtype=float)


# ------------------------------------------------------------ state

(X_T, X_INITIALISED, X_STARTED_STILL, X_LEVER, X_ACCEL_DENSITY, X_GYRO_DENSITY, X_LAST_STILL, X_MOVING_EVIDENCE,
 X_LAST_NHC, X_NHC_COUNT, X_SPIKE_ELAPSED, X_SPIKE_READY, X_HAS_FLOOR, X_DRIVING_SIGN, X_SMOOTHER_PASS,
 X_REPLAYING, X_NIS_SUM, X_NIS_DOF, X_FAULT, X_FAULT_A, X_FAULT_B, X_LAST_FAULT, X_LAST_FAULT_A, X_LAST_FAULT_B,
 X_STILL_UNTIL, X_QUIET_FROM, X_QUIETEST, X_MOUNT_ALIGNED, X_MOUNT_SLACK_DEG, X_SIZE) = range(30)
"""scalars (``FilterArrays.scalars``); NaN in ``X_T``: none yet; ``X_STILL_UNTIL``: the last sample the filter
took for standing (-inf: none); ``X_QUIETEST``: the quietest driving before the ``relearn`` stretch that began at
``X_QUIET_FROM`` (NaN: not asked yet); ``X_MOUNT_ALIGNED``: the first pull-away has been weighed
(:mod:`imu_velocity.mount_alignment`), ``X_MOUNT_SLACK_DEG``: how much further than
``health.max_mount_shift_deg`` the mount may turn after it was aligned"""

COUNTER_NAMES = ('samples', 'calibrating', 'bad_values', 'nonpositive_dt', 'gaps', 'spikes_clipped', 'saturated',
                 'still', 'zupt_updates', 'zupt_rollbacks', 'nhc_updates', 'speed_updates', 'faults',
                 'reinitialisations', 'floor_updates')
GATED_NAMES = ('zupt', 'zaru', 'nhc', 'speed')
(K_SAMPLES, K_CALIBRATING, K_BAD_VALUES, K_NONPOSITIVE_DT, K_GAPS, K_SPIKES_CLIPPED, K_SATURATED, K_STILL,
 K_ZUPT_UPDATES, K_ZUPT_ROLLBACKS, K_NHC_UPDATES, K_SPEED_UPDATES, K_FAULTS, K_REINITIALISATIONS,
 K_FLOOR_UPDATES) = range(15)
K_GATED = len(COUNTER_NAMES)
"""``counts[K_GATED + u]``: updates of kind ``u`` (``U_*``) gated; ``counts[K_REJECTIONS + u]``: rejected in a row"""
K_REJECTIONS = K_GATED + len(GATED_NAMES)
K_SIZE = K_REJECTIONS + len(GATED_NAMES)
U_ZUPT, U_ZARU, U_NHC, U_SPEED = range(4)

SNAPSHOT_SIZE = 3 + 3 + 9 + 3 + 3 + 9 + N_ERR * N_ERR + 2
"""a rollback's state: p, v, R, ba, bg, mount, P, the last NHC time, the lever arm"""
ROLLBACK_SAMPLE_SIZE = 12
"""a rollback's sample: accel, gyro, doubt (6)"""
DRIVING_BLOCKS = 600
"""the driving seconds a filter remembers: (spread of |a|, last stamp) of each"""


class FilterArrays(NamedTuple):
    """The whole state of one strapdown filter, every part an array the compiled path changes in place."""

    scalars: np.ndarray
    counts: np.ndarray
    p: np.ndarray
    v: np.ndarray
    R: np.ndarray
    ba: np.ndarray
    bg: np.ndarray
    mount: np.ndarray
    P: np.ndarray
    gyro_sample_var: np.ndarray
    nhc_sum: np.ndarray
    accel_body: np.ndarray
    floor: np.ndarray
    detector_times: np.ndarray
    detector_rows: np.ndarray
    detector_sums: np.ndarray
    detector_head_count: np.ndarray
    spike_mean: np.ndarray
    spike_var: np.ndarray
    rollback_times: np.ndarray
    rollback_samples: np.ndarray
    rollback_states: np.ndarray
    rollback_head_count: np.ndarray
    standing: np.ndarray
    beyond_doubt: np.ndarray
    driving_block: np.ndarray
    driving_spread: np.ndarray
    driving_head_count: np.ndarray
    mount_start: np.ndarray
    bg_start: np.ndarray
    nis: np.ndarray
    """ring of (d2, dof) rows"""
    nis_head_count: np.ndarray
    relearn: np.ndarray
    """the still stretch a standstill the noise floor does not allow is found in (:mod:`imu_velocity.floor_tracking`)"""


FLOAT_FIELDS = ('scalars', 'p', 'v', 'R', 'ba', 'bg', 'mount', 'P', 'gyro_sample_var', 'nhc_sum', 'accel_body',
                'floor', 'detector_times', 'detector_rows', 'detector_sums', 'spike_mean', 'spike_var',
                'rollback_times', 'rollback_samples', 'rollback_states', 'standing', 'beyond_doubt', 'driving_block',
                'driving_spread', 'mount_start', 'bg_start', 'nis', 'relearn')
RINGS = {'detector_times': 0, 'detector_rows': 0, 'rollback_times': 1, 'rollback_samples': 1,
         'rollback_states': 1, 'nis': 2}
"""the fields that are rings, and which capacity (``L_CAPACITIES`` + i of the layout) each has"""
L_CAPACITIES = len(FLOAT_FIELDS) + 1
"""a layout: the float fields' offsets in the arena (and its end), then the three ring capacities"""


def _shapes(capacities: tuple[int, int, int]) -> dict[str, tuple[int, ...]]:
    d, r, n = capacities
    return {'scalars': (X_SIZE,), 'p': (3,), 'v': (3,), 'R': (3, 3), 'ba': (3,), 'bg': (3,), 'mount': (3, 3),
            'P': (N_ERR, N_ERR), 'gyro_sample_var': (3,), 'nhc_sum': (3,), 'accel_body': (3,), 'floor': (FLOOR_SIZE,),
            'detector_times': (d,), 'detector_rows': (d, 8), 'detector_sums': (8,), 'spike_mean': (3,),
            'spike_var': (3,), 'rollback_times': (r,), 'rollback_samples': (r, ROLLBACK_SAMPLE_SIZE),
            'rollback_states': (r, SNAPSHOT_SIZE), 'standing': (STRETCH_SIZE,), 'beyond_doubt': (STRETCH_SIZE,),
            'driving_block': (MOMENTS_SIZE,), 'driving_spread': (DRIVING_BLOCKS, 2), 'mount_start': (3, 3),
            'bg_start': (3,), 'nis': (n, 2), 'relearn': (STRETCH_SIZE,)}


def new_arena(detector_capacity: int = 256, rollback_capacity: int = 256,
              nis_capacity: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A filter's state in one float and one int array, and its layout (:func:`arrays_view` reads it)."""
    shapes = _shapes((detector_capacity, rollback_capacity, nis_capacity))
    layout = np.zeros(L_CAPACITIES + 3, dtype=np.int64)
    offset = 0
    for i, name in enumerate(FLOAT_FIELDS):
        layout[i] = offset
        offset += int(np.prod(shapes[name]))
    layout[len(FLOAT_FIELDS)] = offset
    layout[L_CAPACITIES:] = detector_capacity, rollback_capacity, nis_capacity
    floats = np.zeros(offset)
    ints = np.zeros(K_SIZE + 8, dtype=np.int64)
    a = arrays_view(floats, ints, layout)
    a.scalars[X_T] = np.nan
    a.scalars[X_STILL_UNTIL] = -np.inf
    a.scalars[X_QUIET_FROM] = np.nan
    a.scalars[X_DRIVING_SIGN] = 1.0
    a.R[:] = a.mount[:] = a.mount_start[:] = np.eye(3)
    return floats, ints, layout


def regrown(floats: np.ndarray, ints: np.ndarray, layout: np.ndarray,
            capacities: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same state in an arena whose rings have these capacities (at least their lengths), each ring's
    entries in order from slot 0."""
    old = arrays_view(floats, ints, layout)
    new_floats, _, new_layout = new_arena(*capacities)
    new = arrays_view(new_floats, ints, new_layout)
    heads = {0: old.detector_head_count, 1: old.rollback_head_count, 2: old.nis_head_count}
    for name in FLOAT_FIELDS:
        source, target = getattr(old, name), getattr(new, name)
        if name in RINGS:
            head, count = int(heads[RINGS[name]][0]), int(heads[RINGS[name]][1])
            target[:count] = source[(head + np.arange(count)) % source.shape[0]]
        else:
            target[...] = source
    for hc in heads.values():
        hc[0] = 0
    return new_floats, ints, new_layout


@njit(cache=True, inline='always')
def arrays_view(floats: np.ndarray, ints: np.ndarray, layout: np.ndarray) -> FilterArrays:
    """The state's parts as views of its arena (:func:`new_arena`)."""
    o = layout
    d, r, n = o[L_CAPACITIES], o[L_CAPACITIES + 1], o[L_CAPACITIES + 2]
    return FilterArrays(
        floats[o[0]:o[1]], ints[0:K_SIZE], floats[o[1]:o[2]], floats[o[2]:o[3]], floats[o[3]:o[4]].reshape((3, 3)),
        floats[o[4]:o[5]], floats[o[5]:o[6]], floats[o[6]:o[7]].reshape((3, 3)),
        floats[o[7]:o[8]].reshape((N_ERR, N_ERR)), floats[o[8]:o[9]], floats[o[9]:o[10]], floats[o[10]:o[11]],
        floats[o[11]:o[12]], floats[o[12]:o[13]], floats[o[13]:o[14]].reshape((d, 8)), floats[o[14]:o[15]],
        ints[K_SIZE:K_SIZE + 2], floats[o[15]:o[16]], floats[o[16]:o[17]], floats[o[17]:o[18]],
        floats[o[18]:o[19]].reshape((r, ROLLBACK_SAMPLE_SIZE)), floats[o[19]:o[20]].reshape((r, SNAPSHOT_SIZE)),
        ints[K_SIZE + 2:K_SIZE + 4], floats[o[20]:o[21]], floats[o[21]:o[22]], floats[o[22]:o[23]],
        floats[o[23]:o[24]].reshape((DRIVING_BLOCKS, 2)), ints[K_SIZE + 4:K_SIZE + 6],
        floats[o[24]:o[25]].reshape((3, 3)), floats[o[25]:o[26]],
        floats[o[26]:o[27]].reshape((n, 2)), ints[K_SIZE + 6:K_SIZE + 8], floats[o[27]:o[28]])


# ------------------------------------------------------------ compiled accessors of the state

MOVING_START_GYRO_BIAS_SIGMA = math.radians(1.0)
"""rad/s per axis: what a filter that has not stood still knows of its gyro bias"""


@njit(cache=True, inline='always')
def speed_of(v: np.ndarray) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@njit(cache=True, inline='always')
def vehicle_velocity_of(r: np.ndarray, v: np.ndarray, mount: np.ndarray) -> np.ndarray:
    """The velocity in the vehicle frame (x forward): mount (R^T v), m/s."""
    return frame_velocities(r, v, mount)[1]


@njit(cache=True, inline='always')
def backing_speed_of(a: FilterArrays) -> float:
    """How fast the filter has the vehicle drive backwards (the pass's driving sign applied), m/s."""
    return -a.scalars[X_DRIVING_SIGN] * vehicle_velocity_of(a.R, a.v, a.mount)[0]


@njit(cache=True, inline='always')
def hold_backing_speed(a: FilterArrays, limit: float) -> None:
    """Take the velocity's backwards part down to ``limit`` (the rest of it stays)."""
    w = vehicle_velocity_of(a.R, a.v, a.mount)
    sign = a.scalars[X_DRIVING_SIGN]
    w[0] = -sign * min(-sign * w[0], limit)
    u = np.empty(3)
    for i in range(3):
        u[i] = a.mount[0, i] * w[0] + a.mount[1, i] * w[1] + a.mount[2, i] * w[2]
    for i in range(3):
        a.v[i] = a.R[i, 0] * u[0] + a.R[i, 1] * u[1] + a.R[i, 2] * u[2]


@njit(cache=True, inline='always')
def turn_tolerance_of(a: FilterArrays, gyro_rate: float) -> float:
    """The mean bias-corrected rate below which a stretch of samples is not a turn, rad/s: ``gyro_rate`` and
    three stds of the gyro bias's doubt (a filter that has not stood still keeps its prior doubt)."""
    if a.scalars[X_STARTED_STILL]:
        doubt = a.P[12, 12] + a.P[13, 13] + a.P[14, 14]
    else:
        doubt = 3.0 * MOVING_START_GYRO_BIAS_SIGMA**2
    return gyro_rate + 3.0 * math.sqrt(max(doubt, 0.0))


@njit(cache=True, inline='always')
def detector_window_of(a: FilterArrays, cfg: np.ndarray) -> float:
    """The still detector's window: the configured one, longer on a noisy sensor."""
    return detector_window_s(cfg[C_STILL:C_STILL_END], a.scalars[X_HAS_FLOOR] != 0.0, a.floor)


@njit(cache=True, inline='always')
def late_window_of(a: FilterArrays, cfg: np.ndarray) -> float:
    """How late a standstill may end: a window, and on a noisy sensor (its window grown) two."""
    window = detector_window_of(a, cfg)
    return 2.0 * window if window > cfg[C_STILL] else window


@njit(cache=True)
def turn_tolerance_in(floats: np.ndarray, ints: np.ndarray, layout: np.ndarray, gyro_rate: float) -> float:
    """:func:`turn_tolerance_of` on a filter's arena (asked at every sample by the smoother)."""
    return turn_tolerance_of(arrays_view(floats, ints, layout), gyro_rate)


# ------------------------------------------------------------ the Python views

def array_field(name: str, doc: str) -> property:
    """A class's property that is the ``name`` part of its ``arrays`` (assigning it copies into it)."""
    def get(self) -> np.ndarray:
        return getattr(self.arrays, name)

    def set_(self, value: np.ndarray) -> None:
        getattr(self.arrays, name)[...] = value

    return property(get, set_, doc=doc)


def scalar_field(index: int, doc: str, kind: type = float) -> property:
    """A class's property that is the scalar at ``index`` of its ``arrays.scalars``, as ``kind``."""
    def get(self):
        return kind(self.arrays.scalars[index])

    def set_(self, value) -> None:
        self.arrays.scalars[index] = value

    return property(get, set_, doc=doc)
