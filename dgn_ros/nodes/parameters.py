"""Typed parameter declarations shared by the nodes and the launcher.

Each node lists its parameters once as :class:`ParameterSpec` (name, default, description,
range). The node declares them from that list, and ``dgn-launch`` checks every parameter file
and override against the same list before any process starts, so that a misspelt name or a
wrong type is one error line naming the file, not a traceback from inside a running node.

This module imports no rclpy at import time; :func:`declare_parameters` imports it lazily.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dgn_ros.core.yaml_io import read_yaml_mapping


_TYPE_NAMES = {bool: "bool", int: "integer", float: "double", str: "string",
               "bool_array": "bool array", "integer_array": "integer array",
               "double_array": "double array", "string_array": "string array"}


class ParameterFileError(ValueError):
    """A parameter file or override that does not fit the node's declared parameters."""


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter. ``default``'s Python type is the parameter's ROS type."""

    name: str
    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    @property
    def kind(self):
        if isinstance(self.default, bool):
            return bool
        if isinstance(self.default, (int, float, str)):
            return type(self.default)
        if isinstance(self.default, (list, tuple)):
            inner = {type(v) for v in self.default} or {float}
            base = inner.pop() if len(inner) == 1 else float
            return {bool: "bool_array", int: "integer_array", float: "double_array",
                    str: "string_array"}[base]
        raise TypeError(f"parameter {self.name}: unsupported default {self.default!r}")

    def check(self, value: Any) -> str | None:
        """None if ``value`` is valid, else the reason (ROS rules: no int → double coercion
        from YAML floats into integers; an integer is accepted for a double)."""
        kind = self.kind
        if kind is bool:
            ok = isinstance(value, bool)
        elif kind is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif kind is float:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        elif kind is str:
            ok = isinstance(value, str)
        else:
            elem = {"bool_array": bool, "integer_array": int, "double_array": (int, float),
                    "string_array": str}[kind]
            ok = isinstance(value, list) and all(
                isinstance(v, elem) and not (kind != "bool_array" and isinstance(v, bool))
                for v in value)
        if not ok:
            return f"expected {_TYPE_NAMES[kind]}, got {type(value).__name__} {value!r}"
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.minimum is not None and value < self.minimum:
                return f"{value!r} is below the minimum {self.minimum:g}"
            if self.maximum is not None and value > self.maximum:
                return f"{value!r} is above the maximum {self.maximum:g}"
        if self.choices and value not in self.choices:
            return f"{value!r} is not one of {', '.join(self.choices)}"
        return None


def check_values(values: dict[str, Any], specs: list[ParameterSpec], where: str) -> None:
    """Raise ParameterFileError for the first unknown name or invalid value."""
    by_name = {s.name: s for s in specs}
    for name, value in values.items():
        spec = by_name.get(name)
        if spec is None:
            known = ", ".join(sorted(by_name)) or "none"
            raise ParameterFileError(f"{where}: unknown parameter '{name}' (declared: {known})")
        reason = spec.check(value)
        if reason:
            raise ParameterFileError(f"{where}: parameter '{name}': {reason}")


def parameters_in_file(path: str | Path, node_name: str, namespace: str = "") -> dict[str, Any]:
    """The ``ros__parameters`` of a ROS 2 parameter file that apply to one node.

    Keys may be the node name, its fully qualified name, or wildcards such as ``/**/name``
    (rcl's rules); later matching sections override earlier ones.
    """
    path = Path(path)
    data = read_yaml_mapping(path, ParameterFileError, "parameter file", empty_ok=False)
    fqn = "/".join(p for p in (namespace.strip("/"), node_name) if p)
    fqn = "/" + fqn
    merged: dict[str, Any] = {}
    for key, section in data.items():
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ParameterFileError(f"{path}: section '{key}' has no 'ros__parameters' mapping")
        params = section["ros__parameters"]
        if not isinstance(params, dict):
            raise ParameterFileError(f"{path}: '{key}.ros__parameters' must be a mapping")
        if _key_matches(str(key), node_name, fqn):
            merged.update(_flatten(params))
    return merged


def _key_matches(key: str, node_name: str, fqn: str) -> bool:
    if key in (node_name, fqn, "/**"):
        return True
    pattern = key if key.startswith("/") else "/" + key
    # rcl: '**' matches any number of namespace levels, '*' one token.
    rx = pattern.replace("/**", "\0").replace("*", "[^/]*").replace("\0", "(/[^/]+)*")
    import re

    return re.fullmatch(rx, fqn) is not None or fnmatch.fnmatch(fqn, pattern)


def _flatten(params: dict, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in params.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def declare_parameters(node, specs: list[ParameterSpec]) -> dict[str, Any]:
    """Declare every spec on an rclpy node with its descriptor; returns the current values.

    Values set later through the parameter services are validated by the same specs.
    """
    from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                    SetParametersResult)

    values = {}
    for spec in specs:
        descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
        if spec.kind is float and (spec.minimum is not None or spec.maximum is not None):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(spec.minimum if spec.minimum is not None else -1e300),
                to_value=float(spec.maximum if spec.maximum is not None else 1e300))]
        elif spec.kind is int and (spec.minimum is not None or spec.maximum is not None):
            descriptor.integer_range = [IntegerRange(
                from_value=int(spec.minimum if spec.minimum is not None else -(2**62)),
                to_value=int(spec.maximum if spec.maximum is not None else 2**62), step=1)]
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        param = node.declare_parameter(spec.name, default, descriptor)
        value = param.value
        reason = spec.check(value)
        if reason:
            raise ParameterFileError(f"node {node.get_name()}: parameter '{spec.name}': {reason}")
        values[spec.name] = value
    by_name = {s.name: s for s in specs}

    def on_set(params):
        for p in params:
            spec = by_name.get(p.name)
            if spec is not None:
                reason = spec.check(p.value)
                if reason:
                    return SetParametersResult(successful=False, reason=f"{p.name}: {reason}")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return values
