"""ROS 2 parameter files: what each node's ``node_name: ros__parameters:`` section holds, as config objects.

One parameter file serves the nodes and the CLI: :func:`load_config` reads a node's section into a
:mod:`imu_velocity.config` object, passing over what only the node declares (:data:`NODE_PARAMETERS`).
ROS-free.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, TypeVar

import yaml

from .config import flatten_mapping, from_flat
from .errors import ConfigError

__all__ = ['NODE_PARAMETERS', 'load_config', 'load_node_parameters', 'parse_parameter_yaml']

T = TypeVar('T')


class _ParameterLoader(yaml.SafeLoader):
    """YAML as ROS 2 parameter files are read: ``6e-5`` is a number (PyYAML's YAML 1.1 wants ``6.0e-5``)."""


_ParameterLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*)?(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'),
    list('-+0123456789.'))


def parse_parameter_yaml(text: str) -> Any:
    """One parameter file's (or one ``--set`` value's) YAML text."""
    return yaml.load(text, Loader=_ParameterLoader)


def load_node_parameters(path: str | Path, node_name: str) -> dict[str, Any]:
    """The ``node_name: ros__parameters:`` mapping of a ROS 2 parameter file (flattened)."""
    path = Path(path)
    try:
        data = parse_parameter_yaml(path.read_text()) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f'{path}: cannot read parameter file: {exc}') from exc
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected a mapping of node names at the top level')
    ours = [k for k in data if str(k).lstrip('/') in NODE_PARAMETERS or k == '/**']
    if data and not ours:
        raise ConfigError(f'{path}: no section for any node of this package (top level: '
                          f'{", ".join(map(str, data))}); expected {" or ".join(NODE_PARAMETERS)} (or /**), '
                          'each with ros__parameters')
    section = data.get(node_name) or data.get(f'/{node_name}') or data.get('/**') or {}
    if not isinstance(section, dict) or (section and 'ros__parameters' not in section):
        raise ConfigError(f'{path}: {node_name}: expected a ros__parameters mapping')
    values = section.get('ros__parameters') or {}
    if not isinstance(values, dict):
        raise ConfigError(f'{path}: {node_name}: ros__parameters: expected a mapping of parameter names, '
                          f'got {values!r}')
    return flatten_mapping(values)


NODE_PARAMETERS: dict[str, frozenset[str]] = {
    'velocity_estimator': frozenset({'imu_topic', 'reliable', 'queue_depth', 'time_jump_reset_s',
                                     'smoothed_path_period_s', 'stale_after_s', 'publish_tf'}),
    'integration_comparison': frozenset({'odom_topic', 'smoothed_path_topic', 'report_dir', 'reliable',
                                         'queue_depth', 'time_jump_reset_s', 'report_timeout_s', 'estimator.'}),
    'imu_driver': frozenset(),
}
"""What each node declares beside its config object (QoS, topics, TF, its report; ``estimator.``: the
comparison node's copy of the estimator's settings): one parameter file serves the nodes and the CLI,
which passes these over. A name ending in ``.`` stands for every name under it."""


def _node_only(node_name: str, name: str) -> bool:
    return any(name == n or (n.endswith('.') and name.startswith(n)) for n in NODE_PARAMETERS.get(node_name, ()))


def load_config(cls: type[T], path: str | Path | None, node_name: str,
                overrides: dict[str, Any] | None = None) -> T:
    """The ``node_name`` section of a parameter file (what only the node uses passed over), then
    ``overrides``, as a ``cls`` config object."""
    values = load_node_parameters(path, node_name) if path else {}
    values = {k: v for k, v in values.items() if not _node_only(node_name, k)}
    values.update(overrides or {})
    return from_flat(cls, values, f'{path}: {node_name}: ' if path else '')
