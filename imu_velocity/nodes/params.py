"""Declares a config dataclass as ROS parameters (with descriptors) and keeps the object in sync."""

from __future__ import annotations

from typing import Any, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node

from ..config import ConfigError, check_value, param_specs

__all__ = ['ConfigParameters']

T = TypeVar('T')


def _descriptor(spec) -> ParameterDescriptor:
    text = spec.description
    if spec.choices:
        text += f' (one of: {", ".join(spec.choices)})'
    d = ParameterDescriptor(description=text, read_only=spec.read_only)
    if isinstance(spec.default, bool):
        return d
    if isinstance(spec.default, int) and (spec.low is not None or spec.high is not None):
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
    elif isinstance(spec.default, float) and (spec.low is not None or spec.high is not None):
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high),
                                                     step=0.0)]
    return d


class ConfigParameters:
    """``node``'s parameters mirror ``config`` (a dataclass from :mod:`imu_velocity.config`).

    Values are checked on every set with the same rules as the YAML loader;
    an invalid value is refused with the reason. ``on_change`` runs after an
    accepted change with the names that changed.
    """

    def __init__(self, node: Node, config: T, prefix: str = '', on_change=None) -> None:
        self.node = node
        self.config = config
        self.prefix = prefix
        self.on_change = on_change
        self.specs = {prefix + s.name: s for s in param_specs(type(config))}
        for name, spec in self.specs.items():
            node.declare_parameter(name, spec.default, _descriptor(spec))
        problems = []
        for name in self.specs:
            try:
                self._assign(name, node.get_parameter(name).value)
            except ConfigError as exc:
                problems.append(str(exc))
        if problems:
            raise ConfigError('; '.join(problems))
        node.add_on_set_parameters_callback(self._on_set)

    def _assign(self, name: str, value: Any) -> None:
        spec = self.specs[name]
        value = check_value(spec, value, f'{self.node.get_name()}: ')
        target = self.config
        *parents, leaf = name[len(self.prefix):].split('.')
        for part in parents:
            target = getattr(target, part)
        setattr(target, leaf, value)

    def _on_set(self, params) -> SetParametersResult:
        mine = [p for p in params if p.name in self.specs]
        for p in mine:
            try:
                check_value(self.specs[p.name], p.value, f'{self.node.get_name()}: ')
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        for p in mine:
            self._assign(p.name, p.value)
        if mine and self.on_change is not None:
            self.on_change([p.name for p in mine])
        return SetParametersResult(successful=True)
