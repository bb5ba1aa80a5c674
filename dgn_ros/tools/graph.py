"""Graph files: one YAML description of a set of nodes, for dgn-launch and for launch_ros.

A graph file (format ``dgn_graph: 1``) lists the processes to run, each with its executable,
namespace, parameter files, parameter overrides, remappings, arguments and respawn policy.
Everything is resolved and checked here, before any process starts: a missing executable or
parameter file, an unknown parameter or a value of the wrong type is a ``GraphError`` naming
the file and the node. ``launch_scripts/*.launch.py`` turns the same description into
``launch_ros.actions.Node`` actions on robots with a full ROS install (one source of truth).

Substitutions in strings: ``$(arg NAME)`` (graph arguments, overridable on the command line as
``NAME:=value``), ``$(env NAME)`` / ``$(env NAME default)``, ``$(find-pkg-share PKG)``.
"""

from __future__ import annotations

import importlib
import os
import re
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from dgn_ros.core.yaml_io import read_yaml_mapping
from dgn_ros.paths import REPO_ROOT
from dgn_ros.tools.cli import ToolError

GRAPH_FORMAT = 1
_NODE_KEYS = {"name", "package", "executable", "namespace", "arguments", "parameters",
              "parameter_overrides", "remappings", "respawn", "respawn_delay", "max_respawns",
              "required", "ros_args", "environment"}
_GRAPH_KEYS = {"dgn_graph", "name", "description", "arguments", "environment",
               "fastdds_profile", "nodes"}
_SUBST = re.compile(r"\$\((arg|env|find-pkg-share)\s+([^)\s]+)(?:\s+([^)]*))?\)")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class GraphError(ToolError):
    """A graph file that cannot be started as written."""


@dataclass
class NodeSpec:
    name: str
    package: str
    executable: str
    executable_path: Path
    namespace: str = ""
    arguments: list[str] = field(default_factory=list)
    parameters: list[Path] = field(default_factory=list)
    parameter_overrides: dict[str, Any] = field(default_factory=dict)
    remappings: list[tuple[str, str]] = field(default_factory=list)
    respawn: bool = False
    respawn_delay: float = 1.0
    max_respawns: int = 20
    required: bool = False
    ros_args: bool = True
    environment: dict[str, str] = field(default_factory=dict)

    def command(self) -> list[str]:
        """The command line of this node's process."""
        cmd = [str(self.executable_path), *self.arguments]
        if self.ros_args:
            cmd += ["--ros-args", "-r", f"__node:={self.name}"]
            if self.namespace:
                cmd += ["-r", f"__ns:={self.namespace}"]
            for path in self.parameters:
                cmd += ["--params-file", str(path)]
            for key, value in self.parameter_overrides.items():
                cmd += ["-p", f"{key}:={_ros_value(value)}"]
            for src, dst in self.remappings:
                cmd += ["-r", f"{src}:={dst}"]
        return cmd

    def launch_ros_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``launch_ros.actions.Node`` describing the same process."""
        params: list[Any] = [str(p) for p in self.parameters]
        if self.parameter_overrides:
            params.append(dict(self.parameter_overrides))
        kwargs: dict[str, Any] = {
            "package": self.package, "executable": self.executable, "name": self.name,
            "parameters": params, "remappings": list(self.remappings),
            "arguments": list(self.arguments), "respawn": self.respawn,
            "respawn_delay": self.respawn_delay, "output": "screen",
        }
        if self.namespace:
            kwargs["namespace"] = self.namespace
        if self.environment:
            kwargs["additional_env"] = dict(self.environment)
        return kwargs


@dataclass
class GraphSpec:
    path: Path
    name: str
    nodes: list[NodeSpec]
    environment: dict[str, str]
    fastdds_profile: str | None
    arguments: dict[str, str]


def load_graph(path: str | os.PathLike, overrides: dict[str, str] | None = None) -> GraphSpec:
    """Read, resolve and validate a graph file. Raises GraphError naming file and node."""
    path = Path(path)
    where = str(path)
    data = read_yaml_mapping(path, GraphError, "graph file", empty_ok=False)
    _unknown(data, _GRAPH_KEYS, where)
    if data.get("dgn_graph") != GRAPH_FORMAT:
        raise GraphError(f"{where}: 'dgn_graph: {GRAPH_FORMAT}' (the format version) is missing "
                         f"or different (found {data.get('dgn_graph')!r})")
    args = _declared_arguments(data.get("arguments") or {}, overrides or {}, where)
    ctx = _Context(args, path.parent, where)
    env = {str(k): ctx.sub(str(v)) for k, v in (data.get("environment") or {}).items()}
    profile = data.get("fastdds_profile", "default")
    if profile not in (None, "default", "none"):
        profile = str(ctx.path(ctx.sub(str(profile)), "fastdds_profile"))
    nodes_data = data.get("nodes")
    if not isinstance(nodes_data, list) or not nodes_data:
        raise GraphError(f"{where}: 'nodes' must be a non-empty list")
    nodes = [_node(i, n, ctx) for i, n in enumerate(nodes_data)]
    seen: dict[str, int] = {}
    for i, node in enumerate(nodes):
        fqn = f"{node.namespace.rstrip('/')}/{node.name}"
        if fqn in seen:
            raise GraphError(f"{where}: nodes[{i}] and nodes[{seen[fqn]}] are both named {fqn}")
        seen[fqn] = i
    return GraphSpec(path=path, name=str(data.get("name") or path.stem), nodes=nodes,
                     environment=env, fastdds_profile=None if profile == "none" else profile,
                     arguments=args)


def parse_overrides(items: list[str]) -> dict[str, str]:
    """``["bag:=bags/x", ...]`` → ``{"bag": "bags/x"}``."""
    out = {}
    for item in items:
        if ":=" not in item:
            raise GraphError(f"argument {item!r}: expected NAME:=VALUE")
        key, value = item.split(":=", 1)
        out[key] = value
    return out


class _Context:
    def __init__(self, args: dict[str, str], base: Path, where: str):
        self.args, self.base, self.where = args, base, where

    def sub(self, text: str) -> str:
        def repl(m: re.Match) -> str:
            kind, name, rest = m.group(1), m.group(2), m.group(3)
            if kind == "arg":
                if name not in self.args:
                    raise GraphError(f"{self.where}: $(arg {name}) is not a declared argument")
                return self.args[name]
            if kind == "env":
                if name in os.environ:
                    return os.environ[name]
                if rest is not None:
                    return rest
                raise GraphError(f"{self.where}: $(env {name}) is not set and has no default")
            return str(find_package_share(name, self.where))

        return _SUBST.sub(repl, text)

    def path(self, text: str, what: str) -> Path:
        p = Path(text).expanduser()
        if not p.is_absolute():
            p = (self.base / p).resolve()
        return p


def find_package_share(package: str, where: str = "") -> Path:
    """The share folder of a package; for dgn_ros in a source checkout, the repository root."""
    if package == "dgn_ros" and (REPO_ROOT / "package.xml").is_file():
        return REPO_ROOT
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(package))
    except Exception:  # noqa: BLE001 - PackageNotFoundError or no AMENT_PREFIX_PATH
        candidate = Path(sys.prefix) / "share" / package
        if candidate.is_dir():
            return candidate
    raise GraphError(f"{where}: package '{package}' not found ($(find-pkg-share {package}))")


def find_executable(package: str, executable: str) -> Path | None:
    """Where ``ros2 run PACKAGE EXECUTABLE`` would find it: PREFIX/lib/PACKAGE/EXECUTABLE.

    Prefixes: AMENT_PREFIX_PATH, then this interpreter's prefix; then PATH as a last resort.
    """
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    for prefix in prefixes:
        candidate = prefix / "lib" / package / executable
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    found = shutil.which(executable)
    return Path(found) if found else None


def parameter_specs(package: str, executable: str):
    """Declared parameters of one of this package's nodes (module dgn_ros.nodes.<executable>)."""
    if package != "dgn_ros" or not _NAME.match(executable):
        return None
    try:
        module = importlib.import_module(f"dgn_ros.nodes.{executable}")
    except ModuleNotFoundError:
        return None
    return getattr(module, "PARAMETERS", None)


def _declared_arguments(decl: Any, overrides: dict[str, str], where: str) -> dict[str, str]:
    if not isinstance(decl, dict):
        raise GraphError(f"{where}: 'arguments' must map names to {{default, description}}")
    out = {}
    for name, spec in decl.items():
        if isinstance(spec, dict):
            default = spec.get("default")
        else:
            default = spec
        out[str(name)] = None if default is None else str(default)
    unknown = set(overrides) - set(out)
    if unknown:
        raise GraphError(f"{where}: unknown argument(s) {', '.join(sorted(unknown))} "
                         f"(declared: {', '.join(sorted(out)) or 'none'})")
    out.update(overrides)
    missing = [k for k, v in out.items() if v is None]
    if missing:
        raise GraphError(f"{where}: argument(s) {', '.join(missing)} need a value "
                         f"(pass {missing[0]}:=VALUE)")
    return out


def _node(index: int, data: Any, ctx: _Context) -> NodeSpec:
    label = f"{ctx.where}: nodes[{index}]"
    if not isinstance(data, dict):
        raise GraphError(f"{label}: must be a mapping")
    if "executable" not in data:
        raise GraphError(f"{label}: 'executable' is required")
    label = f"{ctx.where}: nodes[{index}] ({data.get('name', data['executable'])})"
    _unknown(data, _NODE_KEYS, label)
    package = str(data.get("package", "dgn_ros"))
    executable = ctx.sub(str(data["executable"]))
    name = str(data.get("name", executable)).replace("-", "_")
    if not _NAME.match(name):
        raise GraphError(f"{label}: node name {name!r} is not a valid ROS name")
    exe_path = find_executable(package, executable)
    if exe_path is None:
        raise GraphError(f"{label}: executable '{executable}' of package '{package}' not found "
                         f"(looked in <prefix>/lib/{package}/ and PATH; run make setup?)")
    namespace = ctx.sub(str(data.get("namespace", "")))
    if namespace and not namespace.startswith("/"):
        namespace = "/" + namespace
    param_files = []
    for item in _as_list(data.get("parameters"), label, "parameters"):
        p = ctx.path(ctx.sub(str(item)), "parameters")
        if not p.is_file():
            raise GraphError(f"{label}: parameter file {p} does not exist")
        param_files.append(p)
    overrides = data.get("parameter_overrides") or {}
    if not isinstance(overrides, dict):
        raise GraphError(f"{label}: 'parameter_overrides' must be a mapping")
    overrides = {str(k): _substituted_value(v, ctx) for k, v in overrides.items()}
    remap_data = data.get("remappings") or {}
    if isinstance(remap_data, dict):
        remaps = [(ctx.sub(str(k)), ctx.sub(str(v))) for k, v in remap_data.items()]
    elif isinstance(remap_data, list):
        remaps = []
        for r in remap_data:
            if not (isinstance(r, (list, tuple)) and len(r) == 2):
                raise GraphError(f"{label}: each remapping must be [from, to]")
            remaps.append((ctx.sub(str(r[0])), ctx.sub(str(r[1]))))
    else:
        raise GraphError(f"{label}: 'remappings' must be a mapping or a list of pairs")
    spec = NodeSpec(
        name=name, package=package, executable=executable, executable_path=exe_path,
        namespace=namespace,
        arguments=[ctx.sub(str(a)) for a in _as_list(data.get("arguments"), label, "arguments")],
        parameters=param_files, parameter_overrides=overrides, remappings=remaps,
        respawn=_typed(data, "respawn", bool, False, label),
        respawn_delay=float(_typed(data, "respawn_delay", (int, float), 1.0, label)),
        max_respawns=_typed(data, "max_respawns", int, 20, label),
        required=_typed(data, "required", bool, False, label),
        ros_args=_typed(data, "ros_args", bool, True, label),
        environment={str(k): ctx.sub(str(v)) for k, v in (data.get("environment") or {}).items()},
    )
    _check_parameters(spec, label)
    return spec


def _check_parameters(spec: NodeSpec, label: str) -> None:
    from dgn_ros.nodes.parameters import ParameterFileError, check_values, parameters_in_file

    specs = parameter_specs(spec.package, spec.executable)
    try:
        for path in spec.parameters:
            values = parameters_in_file(path, spec.name, spec.namespace)
            if specs is not None:
                check_values({k: v for k, v in values.items() if k != "use_sim_time"}, specs,
                             f"{path} ({spec.name})")
        if specs is not None:
            check_values({k: v for k, v in spec.parameter_overrides.items()
                          if k != "use_sim_time"}, specs, f"{label}: parameter_overrides")
    except ParameterFileError as exc:
        raise GraphError(str(exc)) from None


def _substituted_value(value: Any, ctx: "_Context") -> Any:
    """A parameter value after substitution; a string that contained a substitution is read
    as YAML afterwards (as launch_ros does), so ``$(arg steps)`` with ``steps:=5`` is the
    integer 5 and ``$(arg flag)`` with ``flag:=true`` the bool True."""
    if not isinstance(value, str):
        return value
    text = ctx.sub(value)
    if text == value or not _SUBST.search(value):
        return text
    try:
        parsed = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return parsed if isinstance(parsed, (bool, int, float, str)) else text


def _as_list(value: Any, label: str, key: str) -> list:
    if value is None:
        return []
    if isinstance(value, (str, int, float)):
        return [value]
    if not isinstance(value, list):
        raise GraphError(f"{label}: '{key}' must be a list")
    return value


def _typed(data: dict, key: str, kind, default, label: str):
    value = data.get(key, default)
    if isinstance(value, bool) and kind in (int, (int, float)):
        raise GraphError(f"{label}: '{key}' must be a number, got {value!r}")
    if not isinstance(value, kind):
        raise GraphError(f"{label}: '{key}' has the wrong type: {value!r}")
    return value


def _unknown(data: dict, allowed: set[str], label: str) -> None:
    extra = sorted(set(map(str, data)) - allowed)
    if extra:
        raise GraphError(f"{label}: unknown key(s) {', '.join(extra)} "
                         f"(allowed: {', '.join(sorted(allowed))})")


def _ros_value(value: Any) -> str:
    """The text of a ``-p name:=value`` override; rcl reads it as YAML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        # Quote what YAML would read as another type (or as nothing): '', 'true', '5', ...
        parsed = yaml.safe_load(value) if value.strip() else None
        if value == "" or not isinstance(parsed, str) or parsed != value:
            return yaml.safe_dump(value, default_style="'").strip().removesuffix("\n...")
    if isinstance(value, (list, dict)):
        return yaml.safe_dump(value, default_flow_style=True).strip()
    return str(value)
