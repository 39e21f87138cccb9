"""Node components: the bench's node classes, by executable name, from the ament index.

Each node package installs ``share/ament_index/resource_index/torsion_components/<package>``
(the way rclcpp_components registers C++ components), one line per node class::

    plant torsion_plant.plant:PlantNode
    p_controller torsion_control.controller_node:ControllerNode p

``name module:class [argument]``: the name is the executable's (``ros2 run <package> <name>``
runs the same node in a process of its own), the class is built with the argument if any.
The container (``torsion_ros.container``) imports a class only when asked for it, so this
package depends on no node package.

Not under ``rclcpp_components`` (the resource ``ros2 component types`` reads): a C++ container
(``component_container``) takes every entry there as ``class;library`` and would try to dlopen a
Python module; ``ros2 run torsion_ros container --list`` lists these instead, and the bench's
container loads them by the same names (``ros2 component load /ComponentManager torsion_control
smc_controller``).
"""
from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

RESOURCE_TYPE = "torsion_components"


@dataclass(frozen=True)
class Component:
    name: str          # executable name
    package: str
    target: str        # module:class
    args: tuple[str, ...] = ()

    def factory(self) -> Callable[..., Any]:
        """The node class (or a callable building it with its argument); keyword arguments go to
        rclpy's Node (``cli_args``, ``parameter_overrides``, ``use_global_arguments``: a load request)."""
        module, _, attr = self.target.partition(":")
        cls: Callable[..., Any] = getattr(importlib.import_module(module), attr)
        return (lambda **node_kw: cls(*self.args, **node_kw)) if self.args else cls


def components() -> dict[str, Component]:
    """Every registered component, by name."""
    from ament_index_python.resources import get_resource, get_resources
    out: dict[str, Component] = {}
    for pkg in sorted(get_resources(RESOURCE_TYPE)):
        content, _ = get_resource(RESOURCE_TYPE, pkg)
        for line in content.splitlines():
            parts = line.split("#", 1)[0].split()
            if len(parts) >= 2:
                out[parts[0]] = Component(parts[0], pkg, parts[1], tuple(parts[2:]))
    return out


def find(name: str, known: dict[str, Component] | None = None) -> Component:
    """A component by ``name`` or ``package/name``; ValueError naming the known ones otherwise."""
    known = components() if known is None else known
    pkg, _, short = name.rpartition("/")
    c = known.get(short)
    if c is None or (pkg and c.package != pkg):
        raise ValueError(f"no node component {name!r}; known: {', '.join(sorted(known))}")
    return c
