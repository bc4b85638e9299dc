"""Configuration objects shared by the nodes and the CLI, and their YAML form.

Every config is a dataclass whose fields carry their ROS parameter metadata
(``param(...)``): a description, a numeric range, allowed choices and
whether the value is read-only once a node runs. Nested dataclasses become
dotted parameter names (``zupt.enabled``), exactly as ROS 2 flattens nested
YAML under ``node_name: ros__parameters:`` (read by :mod:`imu_velocity.parameter_files`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, TypeVar


from .errors import ConfigError

__all__ = [
    'CompareConfig',
    'DriverConfig',
    'EstimatorConfig',
    'ParamSpec',
    'flatten',
    'flatten_mapping',
    'from_flat',
    'param',
    'param_specs',
    'validate',
]

T = TypeVar('T')


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False


def param(default: Any, description: str, *, low: float | None = None, high: float | None = None,
          choices: tuple[str, ...] | None = None, read_only: bool = False) -> Any:
    meta = {'description': description, 'low': low, 'high': high, 'choices': choices,
            'read_only': read_only}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


def _sub(cls: type) -> Any:
    return field(default_factory=cls)


# ---------------------------------------------------------------- estimator

@dataclass
class NoiseConfig:
    accel_noise_density: float = param(
        0.005, 'accelerometer white noise, m/s^2/sqrt(Hz) (road vibration included)', low=1e-6, high=10.0)
    gyro_noise_density: float = param(
        0.0003, 'gyro white noise, rad/s/sqrt(Hz)', low=1e-7, high=1.0)
    accel_bias_random_walk: float = param(
        0.002, 'accelerometer bias random walk, m/s^3/sqrt(Hz)', low=0.0, high=1.0)
    gyro_bias_random_walk: float = param(
        6e-5, 'gyro bias random walk, rad/s^2/sqrt(Hz): what real drives show (a tilt 1-2 deg off after two '
        'minutes without a stop), chosen leave-one-drive-out (make loo)', low=0.0, high=1.0)
    accel_bias_sigma: float = param(
        0.3, 'prior std of the accelerometer bias across gravity at a still start, m/s^2: a still sensor cannot '
        'tell it from tilt, so it starts as tilt with this doubt (MPU-6050 zero-g offset: up to 0.5)',
        low=0.0, high=10.0)
    adapt_from_still_start: bool = param(
        True, 'raise the accelerometer noise to what the still start shows, if higher')
    accel_range: float = param(
        0.0, 'accelerometer full scale, m/s^2, for saturation detection (0 = unknown)', low=0.0, high=2000.0)
    gyro_range: float = param(
        0.0, 'gyro full scale, rad/s, for saturation detection (0 = unknown)', low=0.0, high=100.0)


@dataclass
class CalibrationConfig:
    enabled: bool = param(True, 'still-start calibration: gyro bias, accel bias along gravity, tilt')
    duration_s: float = param(2.0, 'still time collected at the start', low=0.05, high=120.0)
    max_wait_s: float = param(
        30.0, 'give up waiting for a still start after this long and start from the samples seen',
        low=0.0, high=3600.0)
    moving_tilt_s: float = param(
        0.5, 'a start already moving (an initial speed given, or no calibration) takes its tilt from the mean '
        'specific force over this long (0: its first sample alone), s', low=0.0, high=60.0)


@dataclass
class ClockConfig:
    enabled: bool = param(
        True, 'integrate over the sensor\'s own sample clock, learnt from the stamps (a FIFO read late, in '
        'millisecond stamps, in bursts after a stall); off: over the stamps\' own steps')
    window_s: float = param(
        0.25, 'the stamps all this late for this long mean samples were lost, not a stall of the logger (an SD '
        'card write: up to a few hundred ms): the clock moves on, s', low=0.02, high=60.0)


@dataclass
class StillConfig:
    window_s: float = param(0.3, 'length of the still-detector window', low=0.02, high=10.0)
    max_window_s: float = param(
        3.0, 'the window grows on a noisy sensor (as the still start shows it) up to this, s', low=0.02, high=30.0)
    accel_std: float = param(0.17, 'still if the std of |accel| in the window is below, m/s^2', low=0.0, high=10.0)
    gyro_rate: float = param(
        0.02, 'still if the mean bias-corrected |gyro| is below, rad/s (guards slow turns)', low=0.0, high=5.0)
    linear_accel: float = param(
        0.12, 'still if the window mean of the gravity-free acceleration is below, m/s^2', low=0.0, high=10.0)
    max_speed: float = param(
        1.0, 'never declare still while the estimated speed is above this, m/s', low=0.0, high=100.0)
    hold_excess: float = param(
        3.0, 'on a noisy sensor a standstill ends once the detector\'s evidence of moving adds up to its window: '
        'each moving sample counts its dt times the square of the window\'s excess over its threshold, at most '
        'this (1: a whole window of saying moving, however far past)', low=1.0, high=100.0)
    lost_entry: float = param(
        0.9, 'a filter that no longer knows its speed to within max_speed (horizontal velocity std above it) '
        'takes a new standstill only where each of the detector\'s statistics is below this fraction of its '
        'threshold: on a noisy board a smooth cruise reads as standing (1: as any filter)', low=0.1, high=1.0)
    max_vibration: float = param(
        1.0, 'the most a still start may shake (std of |accel|, an idling engine on a loose mount), m/s^2; '
        'later stops are judged against what the still start showed', low=0.0, high=10.0)
    track_floor: bool = param(
        True, 'a stop that shakes more than the still start did (the engine started after the logger, an idle that '
        'changed) becomes the noise floor: a still stretch as loose as a still start, while the filter is slow and '
        'sure of it (a faulty filter: one that began within 1 s of its last standstill), for the calibration time, '
        'quieter than the driving before it')


@dataclass
class ZuptConfig:
    enabled: bool = param(True, 'zero-velocity (and zero-rate) updates while still')
    velocity_sigma: float = param(0.02, 'velocity std of a zero-velocity update, m/s', low=1e-5, high=10.0)


@dataclass
class NhcConfig:
    enabled: bool = param(True, 'non-holonomic constraint: no sideways or vertical vehicle velocity')
    lateral_sigma: float = param(0.1, 'sideways velocity std, m/s', low=1e-4, high=10.0)
    vertical_sigma: float = param(0.1, 'vertical velocity std, m/s', low=1e-4, high=10.0)
    lever_arm_m: float = param(
        1.0, 'how far the sensor sits ahead of the rear axle (behind: negative), the prior of a filter state: '
        'turning at rate w, the sensor slides sideways at w times this, m', low=-20.0, high=20.0)
    lever_arm_sigma_m: float = param(
        1.0, 'prior std of that distance, m (0 = take it as given)', low=0.0, high=20.0)
    level_tilt_sigma_deg: float = param(
        0.0, 'std of a prior that the vehicle stays as level as at the start (0 = off), deg', low=0.0, high=90.0)
    moving_start_level_tilt_sigma_deg: float = param(
        15.0, 'the same prior for a start already moving, until its first standstill: its gyro bias is not known '
        'until then, and nothing else holds the tilt it drifts into (the smoother\'s passes, which know the '
        'bias from a stop, go without; 0 = off; chosen leave-one-drive-out, make loo), deg', low=0.0, high=90.0)
    min_speed: float = param(0.5, 'apply only above this speed, m/s', low=0.0, high=100.0)
    period_s: float = param(
        0.5, 'apply at most this often: the constraint errors are correlated, not white per sample, s (chosen '
        'leave-one-drive-out, make loo)', low=0.0, high=10.0)
    estimate_mount_yaw: bool = param(True, 'estimate the sensor yaw in the vehicle as a filter state')
    align_mount_yaw: bool = param(
        True, 'at the first pull-away after a still start, turn the vehicle frame to the direction the vehicle '
        'drove off in if the sensor\'s yaw is 45 to 135 deg off (a board fitted sideways)')
    mount_tilt_sigma_deg: float = param(
        2.0, 'prior std of the sensor pitch and roll in the vehicle (the start is taken as level), deg',
        low=0.0, high=30.0)


@dataclass
class GatingConfig:
    enabled: bool = param(True, 'Mahalanobis gating of every measurement update')
    chi2_probability: float = param(0.9999, 'gate at this chi-square quantile', low=0.5, high=0.9999999)
    max_consecutive_rejections: int = param(
        200, 'accept an update after this many rejections in a row (resynchronise)', low=1, high=100000)
    spike_sigma: float = param(
        8.0, 'clip accel samples further than this many running stds from the running mean (0 = off)',
        low=0.0, high=100.0)


@dataclass
class AidingConfig:
    speed_topic: str = param('', 'optional nav_msgs/Odometry whose twist.linear.x is the forward speed '
                             '(wheel odometry, GNSS velocity); empty = IMU only', read_only=True)
    speed_sigma: float = param(0.1, 'std of an aiding speed, m/s', low=1e-4, high=100.0)


@dataclass
class HealthConfig:
    enabled: bool = param(True, 'watch the filter for runaway states and inconsistency; re-initialise at the next '
                          'standstill after a fault')
    max_speed: float = param(70.0, 'the vehicle cannot go faster than this, m/s', low=0.1, high=1000.0)
    max_reverse_speed: float = param(
        3.0, 'the vehicle cannot back up faster than this (a robot that reverses at full speed: its max_speed); a '
        'filter that does is held to it and re-initialises at the next standstill, m/s', low=0.0, high=1000.0)
    max_mount_shift_deg: float = param(
        10.0, 'the sensor mounting cannot turn further than this from where the start put it, deg', low=0.1,
        high=180.0)
    max_gyro_bias_shift_dps: float = param(
        2.0, 'the gyro bias cannot wander further than this from its still-start value, deg/s', low=0.001,
        high=100.0)
    standstill_s: float = param(
        15.0, 'the samples alone showing a standstill this long while the filter says it moves is a fault, s '
        '(long: a sensor far noisier than its vehicle\'s vibration shows a steady cruise as standing for seconds)',
        low=0.5, high=3600.0)
    clear_standstill_s: float = param(
        5.0, 'as standstill_s, where a standstill shakes the sensor less than half what the quietest tenth of '
        'the driving so far did, s', low=0.5, high=3600.0)
    min_driving_s: float = param(
        2.0, 'the driving, before a standstill\'s approach, that clear_standstill_s weighs a standstill against, '
        'at least, s (a filter that started moving may have seen no more; chosen leave-one-drive-out, make loo)',
        low=1.0, high=600.0)
    cautious_reinit: bool = param(
        True, 'a faulty live filter re-initialises only at a standstill that settles it, '
        'as smoothing.cautious_reinit does in the smoother\'s passes: a re-initialisation says the vehicle '
        'stands, and a noisy sensor shows slow driving as standing for seconds. Off: at the first standstill the '
        'samples show. Chosen leave-one-drive-out (make loo)')
    nis_window: int = param(200, 'updates the innovation consistency is averaged over', low=10, high=100000)
    max_mean_nis: float = param(
        25.0, 'mean normalised innovation squared per degree of freedom above which the filter is inconsistent',
        low=1.0, high=1e6)


@dataclass
class SmoothingConfig:
    nhc_lateral_sigma: float = param(
        0.2, 'sideways velocity std in both passes of the smoother, m/s', low=1e-4, high=10.0)
    nhc_vertical_sigma: float = param(
        1.0, 'vertical velocity std in both passes of the smoother, m/s: with both ends of a '
        'segment known still the passes need little of the vertical constraint, which body rocking and '
        'potholes corrupt', low=1e-4, high=10.0)
    stop_duration_s: float = param(
        3.0, 'a stop this long ends a smoothed segment: its samples are run once more backwards from the stop '
        '(at least the still-start calibration time plus a still window), s', low=0.5, high=1e6)
    max_segment_s: float = param(
        600.0, 'a drive this long without a stop closes its segment forward-only, and a segment this long at a '
        'stop (parked) closes there, the rest of the stop starting the next (the samples are let go: memory stays '
        'flat at any rate), s', low=10.0, high=1e6)
    cautious_reinit: bool = param(
        True, 'in the smoother\'s passes a faulty filter re-initialises only at a standstill the samples show '
        'beyond doubt, shaking clearly less than the driving did, or at one of health.standstill_s: a '
        're-initialisation says the vehicle stands, and where a noisy sensor shows a cruise as standing that '
        'costs the smoothed distance more than a faulty pass (which the combination already doubts); the '
        'live filter re-initialises at the first standstill. Chosen leave-one-drive-out (make loo)')
    reverse_limit: bool = param(
        False, 'the smoother\'s passes hold to health.max_reverse_speed as the live filter does (a pass past it is '
        'faulty and held there); off, a pass that drifts backwards is left to the combination, which corrects '
        'it through the other pass\'s tilt and biases (a held velocity no longer fits them, and a fault\'s '
        'doubt discards them). Chosen leave-one-drive-out (make loo)')
    live: bool = param(
        False, 'the estimator node smooths the drive stop by stop in a worker process (smoothed/path); '
        'it runs the filter once more per sample, so at 1 kHz on a small machine it can cost the odom path '
        'samples (bench/live.py)', read_only=True)


@dataclass
class EstimatorConfig:
    frame_id: str = param('odom', 'odometry frame (REP-105)', read_only=True)
    child_frame_id: str = param('base_link', 'vehicle body frame (REP-105)', read_only=True)
    initial_speed: float = param(0.0, 'forward speed at the first sample (recordings that start moving), m/s',
                                 low=0.0, high=100.0)
    max_dt: float = param(0.2, 'a sample interval above this is a gap: counted, the filter coasts over it',
                          low=1e-4, high=10.0)
    noise: NoiseConfig = _sub(NoiseConfig)
    clock: ClockConfig = _sub(ClockConfig)
    calibration: CalibrationConfig = _sub(CalibrationConfig)
    still: StillConfig = _sub(StillConfig)
    zupt: ZuptConfig = _sub(ZuptConfig)
    nhc: NhcConfig = _sub(NhcConfig)
    gating: GatingConfig = _sub(GatingConfig)
    aiding: AidingConfig = _sub(AidingConfig)
    health: HealthConfig = _sub(HealthConfig)
    smoothing: SmoothingConfig = _sub(SmoothingConfig)


# ---------------------------------------------------------------- driver

@dataclass
class I2cConfig:
    bus: int = param(1, 'I2C bus number (/dev/i2c-N)', low=0, high=255, read_only=True)
    address: int = param(0x68, 'MPU-6050 address: 0x68 (AD0 low) or 0x69 (AD0 high)', low=0x68, high=0x69,
                         read_only=True)
    gyro_range_code: int = param(0, 'FS_SEL: 0=250, 1=500, 2=1000, 3=2000 deg/s', low=0, high=3)
    accel_range_code: int = param(0, 'AFS_SEL: 0=2, 1=4, 2=8, 3=16 g', low=0, high=3)
    dlpf_cfg: int = param(3, 'DLPF_CFG 0..6 (3 = 44 Hz accel / 42 Hz gyro)', low=0, high=6)
    sample_rate_hz: float = param(100.0, 'output rate (sets SMPLRT_DIV)', low=4.0, high=1000.0)
    use_fifo: bool = param(False, 'read samples through the FIFO instead of 14-byte bursts', read_only=True)
    calibrate_on_start: bool = param(False, 'still-start calibration when the node starts')
    calibration_seconds: float = param(2.0, 'still time used by the start calibration', low=0.1, high=60.0)
    calibration_file: str = param('', 'YAML file the calibration is saved to and loaded from')
    retry_initial_s: float = param(0.05, 'first back-off after an I2C error', low=0.001, high=10.0)
    retry_max_s: float = param(2.0, 'longest back-off', low=0.01, high=60.0)


@dataclass
class BagSourceConfig:
    path: str = param('', 'recording: rosbag2 folder/.mcap/.db3, ROS 1 .bag, thesis .txt or .csv',
                      read_only=True)
    topic: str = param('', 'IMU topic in the bag (empty = the only sensor_msgs/Imu topic)', read_only=True)
    rate: float = param(1.0, 'replay speed factor (0 = as fast as possible)', low=0.0, high=1000.0)
    loop: bool = param(False, 'start again at the end')
    restamp: bool = param(
        True, 'stamp messages on the node clock (the recorded spacing from the replay start) instead of the '
        'recorded stamps, which other live nodes, TF and RViz would take for the past; false for analysis')
    wait_for_subscribers: int = param(
        0, 'start the replay only once this many subscribers are matched (lossless replays)', low=0, high=100)


@dataclass
class SimSourceConfig:
    case: int = param(1, 'thesis test case 1..16', low=1, high=16, read_only=True)
    seed: int = param(1, 'random seed of the scenario', low=0, high=2**31 - 1, read_only=True)
    rate_hz: float = param(100.0, 'sensor rate', low=1.0, high=1000.0, read_only=True)


@dataclass
class DriverConfig:
    source: str = param('sim', 'where samples come from', choices=('i2c', 'bag', 'sim'), read_only=True)
    frame_id: str = param('imu_link', 'frame_id of the published Imu')
    topic: str = param('imu/data_raw', 'output topic', read_only=True)
    reliable: bool = param(False, 'reliable QoS instead of sensor-data (best effort)', read_only=True)
    queue_depth: int = param(10, 'publisher history depth', low=1, high=100000, read_only=True)
    i2c: I2cConfig = _sub(I2cConfig)
    bag: BagSourceConfig = _sub(BagSourceConfig)
    sim: SimSourceConfig = _sub(SimSourceConfig)


# ---------------------------------------------------------------- comparison

@dataclass
class CompareConfig:
    imu_topic: str = param('', 'IMU topic (empty = the only sensor_msgs/Imu topic of a bag; the node: '
                           'imu/data_raw)', read_only=True)
    truth_topic: str = param('', 'ground-truth nav_msgs/Odometry topic (empty = the only one of a bag, if any; '
                             'the node: none)', read_only=True)
    truth_distance: float = param(0.0, 'known route length when there is no truth topic, m (0 = none)',
                                  low=0.0, high=1e7)
    triangle_points: int = param(10, 'repeated triangles: intermediate points per interval (n)', low=1, high=1000)
    triangle_area: str = param('signed', 'triangle area convention', choices=('signed', 'unsigned', 'listing'))
    thesis_noise: bool = param(False, 'thesis mode: random w and v draws in the per-axis filter')
    seed: int = param(0, 'seed of the thesis-mode draws', low=0, high=2**31 - 1)
    baseline_calibration: bool = param(
        True, 'remove the still-start gyro bias and horizontal accel offset before the baselines '
        '(as the thesis logger did on the sensor)')
    align_distance_m: float = param(
        10.0, 'rotate each path about its start so its heading after this distance matches the truth', low=0.0,
        high=1e5)
    forward: bool = param(
        True, 'also report kalman_forward: the causal filter alone, as the estimator node publishes it on odom '
        '(one more pass of the filter over the recording)')


# ---------------------------------------------------------------- machinery

def param_specs(cls_or_obj: Any, prefix: str = '') -> list[ParamSpec]:
    """Flat list of the parameters of a config class (nested ones dotted)."""
    cls = cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj)
    specs: list[ParamSpec] = []
    instance = cls()
    for f in dataclasses.fields(cls):
        value = getattr(instance, f.name)
        if dataclasses.is_dataclass(value):
            specs.extend(param_specs(type(value), f'{prefix}{f.name}.'))
            continue
        m = f.metadata
        specs.append(ParamSpec(f'{prefix}{f.name}', value, m.get('description', ''), m.get('low'),
                               m.get('high'), m.get('choices'), bool(m.get('read_only'))))
    return specs


def flatten(obj: Any, prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out.update(flatten(value, f'{prefix}{f.name}.'))
        else:
            out[f'{prefix}{f.name}'] = value
    return out


def flatten_mapping(mapping: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested mappings as dotted names, as ROS 2 flattens them: ``{'zupt': {'enabled': x}}`` is
    ``{'zupt.enabled': x}``."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            out.update(flatten_mapping(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def check_value(spec: ParamSpec, value: Any, where: str = '') -> Any:
    """Return ``value`` coerced to the spec's type, or raise ConfigError with the reason."""
    name = f'{where}{spec.name}'
    expected = type(spec.default)
    if expected is bool:
        if not isinstance(value, bool):
            raise ConfigError(f'{name}: expected true or false, got {value!r}')
    elif expected is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f'{name}: expected an integer, got {value!r}')
    elif expected is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{name}: expected a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f'{name}: expected a finite number, got {value}')
    elif expected is str and not isinstance(value, str):
        raise ConfigError(f'{name}: expected a string, got {value!r}')
    elif expected is str and spec.default and not value.strip():
        # a frame or topic name that has a default must have some value (empty is no frame at all)
        raise ConfigError(f'{name}: expected a name, got an empty string (the default is {spec.default!r})')
    if spec.low is not None and value < spec.low:
        raise ConfigError(f'{name}: {value} is below the minimum {spec.low}')
    if spec.high is not None and value > spec.high:
        raise ConfigError(f'{name}: {value} is above the maximum {spec.high}')
    if spec.choices is not None and value not in spec.choices:
        raise ConfigError(f'{name}: {value!r} is not one of {", ".join(spec.choices)}')
    return value


def from_flat(cls: type[T], values: dict[str, Any], where: str = '') -> T:
    """Build ``cls`` from flat (dotted) or nested values; unknown names are an error."""
    values = flatten_mapping(values)
    specs = {s.name: s for s in param_specs(cls)}
    unknown = sorted(set(values) - set(specs))
    if unknown:
        raise ConfigError(f'{where}unknown parameter(s) {", ".join(unknown)}; known: {", ".join(sorted(specs))}')
    obj = cls()
    for name, value in values.items():
        value = check_value(specs[name], value, where)
        target = obj
        *parents, leaf = name.split('.')
        for part in parents:
            target = getattr(target, part)
        setattr(target, leaf, value)
    return obj


def validate(obj: Any) -> None:
    """Re-check every value of a config object against its spec."""
    specs = {s.name: s for s in param_specs(type(obj))}
    for name, value in flatten(obj).items():
        check_value(specs[name], value)


__all__ += ['AidingConfig', 'BagSourceConfig', 'CalibrationConfig', 'ClockConfig', 'GatingConfig', 'HealthConfig',
            'I2cConfig', 'NhcConfig', 'NoiseConfig', 'SimSourceConfig', 'StillConfig', 'ZuptConfig',
            'check_value']
