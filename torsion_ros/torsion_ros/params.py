"""Declared parameter schemas: every parameter a node takes, with its default and description.

rclpy ignores an override nobody declares, and refuses ``-p control_period_s:=1`` (an integer
where the default is a float) with a long traceback; ``ParamSchema.declare`` makes both one-line
errors or, for the integer, accepts it as the float a ROS user means.
"""
from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter

#: Parameters rclpy itself handles on every node.
BUILTIN = {"use_sim_time", "qos_overrides", "start_type_description_service",
           "use_intra_process_comms"}   # the last: torsion_ros.intra, declared on every node by the runner

_TYPE_NAMES = {bool: "a bool", int: "an integer", float: "a number", str: "a string", list: "a list"}


def _coerce(name: str, default: Any, override: Parameter) -> Parameter | None:
    """An integer (or integer list) override of a float (list) parameter, as a double; else None."""
    t = override.type_
    if isinstance(default, float) and not isinstance(default, bool) and t == Parameter.Type.INTEGER:
        return Parameter(name, Parameter.Type.DOUBLE, float(override.value))
    if (isinstance(default, (list, tuple)) and default and all(isinstance(v, float) for v in default)
            and t == Parameter.Type.INTEGER_ARRAY):
        return Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in override.value])
    return None


def _section_regex(key: str) -> re.Pattern:
    """rcl's node-name pattern of a params-file section (``plant``, ``/ns/plant``, ``/**``, ``/**/plant``,
    ``/*/plant``) as a regex on the node's fully qualified name."""
    key = key if key.startswith("/") else "/" + key
    parts = []
    for tok in key.strip("/").split("/"):
        parts.append("(/[^/]+)*" if tok == "**" else "/" + re.escape(tok).replace(r"\*", "[^/]*"))
    return re.compile("".join(parts) + "$")


def _sections(tree: Any, prefix: str = "") -> Iterable[tuple[str, dict]]:
    """(node pattern, its ros__parameters) of a params-file YAML tree (flat or nested namespaces)."""
    if not isinstance(tree, dict):
        return
    for k, v in tree.items():
        name = f"{prefix}/{k}" if prefix else str(k)
        if isinstance(v, dict) and "ros__parameters" in v:
            yield name, v["ros__parameters"] if isinstance(v["ros__parameters"], dict) else {}
        elif isinstance(v, dict):
            yield from _sections(v, name)


class Composition:
    """Strict parameter checks for several nodes in one process (the container).

    In one process the command line's ``-p name:=value`` and a params file's wildcard sections
    (``/**``, ``/*/plant``) reach every node whose name they match, also nodes that have no such
    parameter: meant for whichever node knows the name (``use_sim_time``, ``control_period_s`` of
    the plant and the analyzer). Such a shared override that a node does not know is no error
    for that node as long as another node of the process declares it; one that no node of the
    process declares is (``check()`` after every node is built). An override from a section that
    names the node itself stays strict, as in a process of its own.
    """

    def __init__(self, args: Iterable[str]) -> None:
        self.wildcard: list[tuple[re.Pattern, set[str]]] = []
        self.exact: list[tuple[re.Pattern, set[str]]] = []
        self.global_p: set[str] = set()
        self.known: set[str] = set(BUILTIN)
        self.shared_unknown: dict[str, list[str]] = {}
        a = list(args)
        for i, tok in enumerate(a[:-1]):
            nxt = a[i + 1]
            if tok == "--params-file":
                self._read(nxt)
            elif tok in ("-p", "--param") and ":=" in nxt:
                self.global_p.add(nxt.split(":=", 1)[0].split(".")[0])

    def _read(self, path: str) -> None:
        import yaml
        try:
            tree = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError):
            return                       # rcl reports the file itself
        for pattern, params in _sections(tree):
            keys = {str(k).split(".")[0] for k in params}
            (self.wildcard if "*" in pattern else self.exact).append((_section_regex(pattern), keys))

    def shared_for(self, fqn: str) -> set[str]:
        """Overrides that reach node ``fqn`` only as shared ones (wildcard sections, global -p)."""
        shared = set(self.global_p)
        for rx, keys in self.wildcard:
            if rx.match(fqn):
                shared |= keys
        for rx, keys in self.exact:
            if rx.match(fqn):
                shared -= keys
        return shared

    def check(self) -> None:
        """After every node is built: a shared override no node of the process declares is an error."""
        orphans = {k: v for k, v in self.shared_unknown.items() if k not in self.known}
        if orphans:
            k, nodes = sorted(orphans.items())[0]
            raise ValueError(f"unknown parameter(s) {sorted(orphans)} (from -p or a wildcard params-file section): "
                             f"no node of this process declares them (nodes {', '.join(nodes)}, ...)")


#: Set by the container (``torsion_ros.container``) before it builds its nodes.
COMPOSITION: Composition | None = None


class ParamSchema:
    """A declared parameter schema: name -> (default, description).

    ``declare(node)`` declares them all and fails with one line (``ValueError``) on any override
    (from a params file or ``-p``) that the schema does not know, since rclpy would otherwise
    ignore it silently, and on an override of the wrong type (in a container: see Composition).
    Integers are accepted where the
    default is a float (``-p control_period_s:=1``, ``kp: 1`` in a params file), integer lists
    where it is a list of floats.
    """

    def __init__(self, entries: Mapping[str, tuple[Any, str]]) -> None:
        self.entries = dict(entries)

    def declare(self, node: Node) -> dict[str, Any]:
        from rcl_interfaces.msg import ParameterDescriptor
        from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
        overrides = getattr(node, "_parameter_overrides", None)
        if overrides is None:
            overrides = {}
        unknown = sorted(k for k in overrides if k.split(".")[0] not in set(self.entries) | BUILTIN)
        comp = COMPOSITION
        if comp is not None:
            comp.known |= set(self.entries)
            shared = comp.shared_for(node.get_fully_qualified_name())
            for k in unknown:
                if k.split(".")[0] in shared:
                    comp.shared_unknown.setdefault(k.split(".")[0], []).append(node.get_name())
            unknown = [k for k in unknown if k.split(".")[0] not in shared]
        if unknown:
            raise ValueError(f"unknown parameter(s) {unknown} for node {node.get_name()}; "
                             f"known: {sorted(self.entries)}")
        for name, (default, desc) in self.entries.items():
            ov = overrides.get(name)
            if ov is not None:
                fixed = _coerce(name, default, ov)
                if fixed is not None:
                    overrides[name] = fixed
            try:
                node.declare_parameter(name, default, ParameterDescriptor(description=desc))
            except (InvalidParameterTypeException, InvalidParameterValueException, TypeError) as err:
                want = _TYPE_NAMES.get(type(default), type(default).__name__)
                got = overrides[name].value if name in overrides else "?"
                raise ValueError(f"parameter '{name}' of node {node.get_name()} must be {want} "
                                 f"(default {default!r}), got {got!r}") from err
        return self.values(node)

    def values(self, node: Node) -> dict[str, Any]:
        return {n: node.get_parameter(n).value for n in self.entries}
