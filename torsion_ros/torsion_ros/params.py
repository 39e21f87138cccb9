"""Declared parameter schemas: every parameter a node takes, with its default and description,
which of them may change while the node runs, and where each value came from.

rclpy ignores an override nobody declares, and refuses ``-p control_period_s:=1`` (an integer
where the default is a float) with a long traceback; ``ParamSchema.declare`` makes both one-line
errors or, for the integer, accepts it as the float a ROS user means.

Changes at run time (``ros2 param set``, the SetParameters service) go through one mechanism:
a parameter the schema does not list as ``live`` is declared read-only (its descriptor says so,
and rclpy refuses a change: "Trying to set a read-only parameter"); a live one is checked by the
node's ``check`` (the same function that checks the start-up values, on the whole set as it would
be after the change), then handed to the node's ``apply`` and only then reported as set. The
parameter services run in the executor's turn, which the hot loop (torsion_ros.loop) gives between
two passes, so a change lands between two steps and never inside a callback; what a node applies
later (the analyzer: at the next sweep point) its ``live`` text says, and ``ros2 param describe``
shows it (the descriptor's additional_constraints).

A value a node refuses at start-up is named with where it came from: ``parameter 'mode' (run.yaml,
section /**) must be lockstep or realtime, got 'torque'`` (``Sources``: the process's params files,
section by section, and ``-p``, in command-line order as rcl applies them).
"""
from __future__ import annotations

import re
import sys
from collections.abc import Callable, Iterable, Mapping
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


def _section_regex(key: str) -> re.Pattern[str]:
    """rcl's node-name pattern of a params-file section (``plant``, ``/ns/plant``, ``/**``, ``/**/plant``,
    ``/*/plant``) as a regex on the node's fully qualified name."""
    key = key if key.startswith("/") else "/" + key
    parts = []
    for tok in key.strip("/").split("/"):
        parts.append("(/[^/]+)*" if tok == "**" else "/" + re.escape(tok).replace(r"\*", "[^/]*"))
    return re.compile("".join(parts) + "$")


def _sections(tree: Any, prefix: str = "") -> Iterable[tuple[str, dict[str, Any]]]:
    """(node pattern, its ros__parameters) of a params-file YAML tree (flat or nested namespaces)."""
    if not isinstance(tree, dict):
        return
    for k, v in tree.items():
        name = f"{prefix}/{k}" if prefix else str(k)
        if isinstance(v, dict) and "ros__parameters" in v:
            yield name, v["ros__parameters"] if isinstance(v["ros__parameters"], dict) else {}
        elif isinstance(v, dict):
            yield from _sections(v, name)


class ParamError(ValueError):
    """A parameter value a node refuses: ``ParamError(name, "must be >= 0, got -1")``; the schema adds
    where the value came from."""

    def __init__(self, name: str, must: str) -> None:
        self.name, self.must = name, must
        super().__init__(f"parameter '{name}' {must}")


class Sources:
    """Where the parameter overrides of a process come from: each params-file section and each
    ``-p``, in command-line order (rcl's order: a later source wins; within a file, a later section)."""

    def __init__(self, args: Iterable[str]) -> None:
        #: (label, node-name regex or None for -p, parameter names); label: "run.yaml, section /**" or "-p"
        self.entries: list[tuple[str, re.Pattern[str] | None, set[str], bool]] = []
        a = list(args)
        if "--ros-args" in a:
            a = a[a.index("--ros-args"):]
        else:
            a = []
        for i, tok in enumerate(a[:-1]):
            nxt = a[i + 1]
            if tok == "--params-file":
                self._read(nxt)
            elif tok in ("-p", "--param") and ":=" in nxt:
                self.entries.append((f"-p {nxt}", None, {nxt.split(":=", 1)[0].split(".")[0]}, True))

    def _read(self, path: str) -> None:
        import yaml
        try:
            tree = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError):
            return                       # rcl reports the file itself
        for pattern, params in _sections(tree):
            keys = {str(k).split(".")[0] for k in params}
            self.entries.append((f"{path}, section {pattern}", _section_regex(pattern), keys, "*" in pattern))

    def origin(self, fqn: str, name: str) -> str | None:
        """Where node ``fqn``'s value of ``name`` came from (the last source that sets it), None: the default."""
        found = None
        for label, rx, keys, _ in self.entries:
            if name in keys and (rx is None or rx.match(fqn)):
                found = label
        return found


#: The process's arguments (the runner sets them; default sys.argv), and a loading container's
#: label for the overrides of a node it loads (those come from the load request, not the command line).
ARGS: list[str] | None = None
LOADING: str | None = None


def origin_of(node: Node, name: str) -> str:
    """`` (run.yaml, section /**)``, `` (-p mode:=x)``, `` (load_node request)`` or '' (the default)."""
    if LOADING is not None:
        overrides = getattr(node, "_parameter_overrides", None) or {}
        return f" ({LOADING})" if name in overrides else ""
    where = Sources(ARGS if ARGS is not None else sys.argv).origin(node.get_fully_qualified_name(), name)
    return f" ({where})" if where else ""


def explain(node: Node, err: Exception, names: Iterable[str]) -> str:
    """The one-line text of a start-up refusal, naming where each parameter it names got its value."""
    if isinstance(err, ParamError):
        return f"parameter '{err.name}'{origin_of(node, err.name)} {err.must}"
    text = str(err)
    where = [f"{n}{origin_of(node, n)}" for n in sorted(names)
             if re.search(rf"(?<![\w.]){re.escape(n)}(?![\w])", text) and origin_of(node, n)]
    return f"{text} [{', '.join(where)}]" if where else text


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
        src = Sources(args)
        self.wildcard = [(rx, keys) for _, rx, keys, wild in src.entries if rx is not None and wild]
        self.exact = [(rx, keys) for _, rx, keys, wild in src.entries if rx is not None and not wild]
        self.global_p: set[str] = {k for _, rx, keys, _ in src.entries if rx is None for k in keys}
        self.known: set[str] = set(BUILTIN)
        self.shared_unknown: dict[str, list[str]] = {}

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


#: what a read-only parameter's descriptor says (ros2 param describe: additional constraints)
FIXED = "read-only: fixed when the node starts (restart it to change this)"


class ParamSchema:
    """A declared parameter schema: name -> (default, description); ``live``: name -> how a change
    at run time applies (every other parameter is read-only); ``check(p)``: the node's checks of a
    whole value set (raise ParamError or ValueError), run at start-up and before a live change.

    ``declare(node, apply=...)`` declares them all and fails with one line (``ValueError``) on any
    override (from a params file or ``-p``) that the schema does not know, since rclpy would
    otherwise ignore it silently, on an override of the wrong type (in a container: see
    Composition) and on what ``check`` refuses, naming where the value came from. Integers are
    accepted where the default is a float (``-p control_period_s:=1``, ``kp: 1`` in a params
    file, ``ros2 param set /plant command_limit 1``), integer lists where it is a list of floats.
    It returns the values as a dict that stays current: a live change accepted by ``check`` is
    written into it, then ``apply(changed_names)`` runs (a ValueError there refuses the change and
    restores the dict).
    """

    def __init__(self, entries: Mapping[str, tuple[Any, str]], *, live: Mapping[str, str] | None = None,
                 check: Callable[[dict[str, Any]], None] | None = None) -> None:
        self.entries = dict(entries)
        self.live = dict(live or {})
        unknown = sorted(set(self.live) - set(self.entries))
        if unknown:
            raise KeyError(f"live parameter(s) {unknown} not in the schema")
        self.check = check

    def declare(self, node: Node, apply: Callable[[set[str]], None] | None = None) -> dict[str, Any]:
        from rcl_interfaces.msg import ParameterDescriptor
        from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
        overrides = getattr(node, "_parameter_overrides", None)
        if overrides is None:
            overrides = {}
        unknown = sorted(k for k in overrides if k.split(".")[0] not in set(self.entries) | BUILTIN)
        comp = COMPOSITION
        if comp is not None and LOADING is None:
            comp.known |= set(self.entries)
            shared = comp.shared_for(node.get_fully_qualified_name())
            for k in unknown:
                if k.split(".")[0] in shared:
                    comp.shared_unknown.setdefault(k.split(".")[0], []).append(node.get_name())
            unknown = [k for k in unknown if k.split(".")[0] not in shared]
        if unknown:
            where = "; ".join(o[2:-1] for o in (origin_of(node, k.split('.')[0]) for k in unknown) if o)
            raise ValueError(f"unknown parameter(s) {list(unknown)}{f' ({where})' if where else ''} for node "
                             f"{node.get_name()}; known: {sorted(self.entries)}")
        for name, (default, desc) in self.entries.items():
            ov = overrides.get(name)
            if ov is not None:
                fixed = _coerce(name, default, ov)
                if fixed is not None:
                    overrides[name] = fixed
            how = self.live.get(name)
            descriptor = ParameterDescriptor(description=desc, read_only=how is None,
                                             additional_constraints=f"live: {how}" if how else FIXED)
            try:
                node.declare_parameter(name, default, descriptor)
            except (InvalidParameterTypeException, InvalidParameterValueException, TypeError) as err:
                want = _TYPE_NAMES.get(type(default), type(default).__name__)
                got = overrides[name].value if name in overrides else "?"
                raise ValueError(f"parameter '{name}'{origin_of(node, name)} of node {node.get_name()} must be "
                                 f"{want} (default {default!r}), got {got!r}") from err
        values = self.values(node)
        if self.check is not None:
            try:
                self.check(values)
            except ValueError as err:
                raise ValueError(explain(node, err, self.entries)) from err
        self._serve(node, values, apply)
        return values

    def _serve(self, node: Node, values: dict[str, Any], apply: Callable[[set[str]], None] | None) -> None:
        """The run-time half: int -> float where the default is a float, then check, store, apply."""
        from rcl_interfaces.msg import SetParametersResult
        entries, check = self.entries, self.check

        def coerce(params: list[Parameter]) -> list[Parameter]:
            out = []
            for prm in params:
                fixed = _coerce(prm.name, entries[prm.name][0], prm) if prm.name in entries else None
                out.append(fixed or prm)
            return out

        def on_set(params: list[Parameter]) -> SetParametersResult:
            changes = {prm.name: prm.value for prm in params if prm.name in entries}
            if not changes:
                return SetParametersResult(successful=True)
            before = {k: values[k] for k in changes}
            try:
                if check is not None:
                    check({**values, **changes})
                values.update(changes)
                if apply is not None:
                    apply(set(changes))
            except ValueError as err:
                values.update(before)
                return SetParametersResult(successful=False, reason=str(err))
            node.get_logger().info("set at run time: " + ", ".join(f"{k} = {v!r}" for k, v in changes.items()))
            return SetParametersResult(successful=True)

        if hasattr(node, "add_pre_set_parameters_callback"):
            node.add_pre_set_parameters_callback(coerce)
        node.add_on_set_parameters_callback(on_set)

    def values(self, node: Node) -> dict[str, Any]:
        return {n: node.get_parameter(n).value for n in self.entries}
