"""Parameter files and values: read as ROS 2 reads them, checked against each parameter's spec."""

from __future__ import annotations

import pytest

from imu_velocity.config import EstimatorConfig
from imu_velocity.parameter_files import load_config, parse_parameter_yaml
from imu_velocity.errors import ConfigError


def test_exponent_without_a_point_is_a_number(tmp_path):
    # ROS 2's parameter parser takes 6e-5 as a double; PyYAML alone reads it as a string
    cfg = tmp_path / 'p.yaml'
    cfg.write_text('velocity_estimator:\n  ros__parameters:\n    noise:\n      gyro_bias_random_walk: 6e-5\n')
    assert load_config(EstimatorConfig, cfg, 'velocity_estimator').noise.gyro_bias_random_walk == 6e-5
    assert parse_parameter_yaml('[1E3, -2e-1, +5e+0, 7, abc, 1.5]') == [1000.0, -0.2, 5.0, 7, 'abc', 1.5]


def test_a_word_is_still_not_a_number(tmp_path):
    cfg = tmp_path / 'p.yaml'
    cfg.write_text('velocity_estimator:\n  ros__parameters:\n    noise:\n      gyro_bias_random_walk: e5\n')
    with pytest.raises(ConfigError, match="noise.gyro_bias_random_walk: expected a number, got 'e5'"):
        load_config(EstimatorConfig, cfg, 'velocity_estimator')


@pytest.mark.parametrize('text, message', [
    ('velocity_estimator: 5\n', 'expected a ros__parameters mapping'),
    ('velocity_estimator:\n  ros__parameters: 5\n', 'ros__parameters: expected a mapping'),
    ('- a\n- b\n', 'expected a mapping of node names'),
    ('velocity_estimator: [\n', 'cannot read parameter file')])
def test_a_malformed_parameter_file_names_itself(tmp_path, text, message):
    cfg = tmp_path / 'p.yaml'
    cfg.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_config(EstimatorConfig, cfg, 'velocity_estimator')
    assert str(cfg) in str(info.value)


def test_a_binary_parameter_file_is_refused(tmp_path):
    cfg = tmp_path / 'p.yaml'
    cfg.write_bytes(bytes(range(256)))
    with pytest.raises(ConfigError, match='cannot read parameter file'):
        load_config(EstimatorConfig, cfg, 'velocity_estimator')


def test_nan_is_not_a_setting(tmp_path):
    cfg = tmp_path / 'p.yaml'
    cfg.write_text('velocity_estimator:\n  ros__parameters:\n    still:\n      window_s: .nan\n')
    with pytest.raises(ConfigError, match='still.window_s: expected a finite number, got nan'):
        load_config(EstimatorConfig, cfg, 'velocity_estimator')


def test_a_frame_name_cannot_be_empty(tmp_path):
    from imu_velocity.config import DriverConfig

    cfg = tmp_path / 'p.yaml'
    cfg.write_text("imu_driver:\n  ros__parameters:\n    frame_id: ''\n")
    with pytest.raises(ConfigError, match="frame_id: expected a name, got an empty string"):
        load_config(DriverConfig, cfg, 'imu_driver')
    optional = tmp_path / 'q.yaml'
    optional.write_text("velocity_estimator:\n  ros__parameters:\n    aiding:\n      speed_topic: ''\n")
    assert load_config(EstimatorConfig, optional, 'velocity_estimator').aiding.speed_topic == ''


@pytest.mark.parametrize('factory,config_attr', [('estimator', 'config'), ('comparison', 'config'),
                                                  ('driver', 'config')])
def test_node_parameters_are_the_config_and_the_listed_node_only_ones(ros, factory, config_attr):
    """One parameter file serves the nodes and the CLI: what a node declares beside its config object is
    listed in NODE_PARAMETERS, which the CLI's loader passes over."""
    from imu_velocity.config import param_specs
    from imu_velocity.parameter_files import NODE_PARAMETERS

    if factory == 'estimator':
        from imu_velocity.nodes.estimator import VelocityEstimatorNode as cls
    elif factory == 'comparison':
        from imu_velocity.nodes.comparison import IntegrationComparisonNode as cls
    else:
        from imu_velocity.nodes.driver import ImuDriverNode as cls
    node = ros.add(cls(context=ros.context))
    declared = {n for n in node._parameters if n not in ('use_sim_time', 'start_type_description_service')}
    own = {s.name for s in param_specs(type(getattr(node, config_attr)))}
    extra = declared - own
    listed = NODE_PARAMETERS[node.get_name()]
    assert {n for n in extra if not any(n.startswith(p) for p in listed if p.endswith('.'))} == {
        n for n in listed if not n.endswith('.')}


def test_the_shipped_parameter_file_serves_the_cli_too():
    from imu_velocity.config import CompareConfig

    from conftest import REPO

    path = REPO / 'config' / 'imu_velocity.yaml'
    assert load_config(EstimatorConfig, path, 'velocity_estimator').smoothing.live
    assert load_config(CompareConfig, path, 'integration_comparison').triangle_points == 10
    with pytest.raises(ConfigError, match='unknown parameter'):
        load_config(CompareConfig, path, 'integration_comparison', {'report_dirr': 'x'})
