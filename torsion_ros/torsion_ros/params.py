"""Declared parameter schemas: every parameter a node takes, with its default and description.

rclpy ignores an override nobody declares, and refuses ``-p control_period_s:=1`` (an integer
where the default is a float) with a long traceback; ``ParamSchema.declare`` makes both one-line
errors or, for the integer, accepts it as the float a ROS user means.
"""
from __future__ import annotations

from typing import Any, Mapping

from rclpy.node import Node
from rclpy.parameter import Parameter

#: Parameters rclpy itself handles on every node.
BUILTIN = {"use_sim_time", "qos_overrides", "start_type_description_service"}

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


class ParamSchema:
    """A declared parameter schema: name -> (default, description).

    ``declare(node)`` declares them all and fails with one line (``ValueError``) on any override
    (from a params file or ``-p``) that the schema does not know, since rclpy would otherwise
    ignore it silently, and on an override of the wrong type. Integers are accepted where the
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
