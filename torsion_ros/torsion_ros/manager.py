"""The container's ROS 2 face: composition_interfaces' load_node, unload_node and list_nodes.

A node (``ComponentManager`` by default, as rclcpp_components' containers name theirs) in the
container process (``torsion_ros.container``) serving

- ``~/_container/list_nodes``: every node of the container (those named on its command line, then
  the loaded ones), with unique ids from 1 in that order;
- ``~/_container/load_node``: builds a component (``torsion_ros.components``: the request's
  package_name and plugin_name are the component's package and name, e.g. ``torsion_control``
  ``smc_controller``) with the request's node name, namespace, remappings, log level and parameters,
  and nothing of the container's own command line (``use_global_arguments=False``, as rclcpp's
  ComponentManager does), then serves it on the container's hot loop from the next pass; a bad
  parameter is the node's one-line refusal in ``error_message``;
- ``~/_container/unload_node``: closes a loaded node (its ``close()``: a recorder closes its bag)
  and takes it out of the loop.

A loaded node that is done (an analyzer at the end of its sweep) is unloaded the same way. The
nodes named on the container's command line end with the run (the container's ``--until``).
The services run in the executor's turn of the hot loop, between two passes: a node is never
added or removed while a callback runs.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from rclpy.node import Node

from torsion_ros import params as params_mod
from torsion_ros.components import Component, find

if TYPE_CHECKING:
    from composition_interfaces.srv import ListNodes, LoadNode, UnloadNode
    from torsion_ros.loop import HotLoop

EXTRA_ARGUMENTS = {"use_intra_process_comms"}     # rclcpp's; every node of this process is intra-process anyway


class ComponentManager(Node):
    def __init__(self, name: str, known: dict[str, Component]) -> None:
        super().__init__(name, use_global_arguments=False)
        from composition_interfaces.srv import ListNodes, LoadNode, UnloadNode
        self.known = known
        self.hot_loop: HotLoop | None = None   # told by the loop (torsion_ros.loop.HotLoop.add)
        self.ids: dict[int, Node] = {}       # unique id -> node
        self.loaded: set[int] = set()
        self.next_id = 1
        self.create_service(LoadNode, "~/_container/load_node", self.on_load)
        self.create_service(UnloadNode, "~/_container/unload_node", self.on_unload)
        self.create_service(ListNodes, "~/_container/list_nodes", self.on_list)
        self.create_timer(0.1, self.unload_done)

    def started_with(self, nodes: list[Node]) -> None:
        """The nodes built from the container's command line (ids 1..n)."""
        for n in nodes:
            self.ids[self.next_id] = n
            self.next_id += 1

    # --- services ---------------------------------------------------------------
    def on_list(self, request: ListNodes.Request, response: ListNodes.Response) -> ListNodes.Response:
        response.unique_ids = list(self.ids)
        response.full_node_names = [n.get_fully_qualified_name() for n in self.ids.values()]
        return response

    def on_load(self, request: LoadNode.Request, response: LoadNode.Response) -> LoadNode.Response:
        try:
            node = self.build(request)
        except Exception as err:  # noqa: BLE001 - a component that cannot be built is refused, the container goes on
            response.success, response.error_message = False, str(err)
            self.get_logger().error(f"load_node {request.package_name}/{request.plugin_name}: {err}")
            return response
        uid = self.next_id
        self.next_id += 1
        self.ids[uid] = node
        self.loaded.add(uid)
        if self.executor is not None:
            self.executor.add_node(node)
        if self.hot_loop is not None:
            self.hot_loop.add(node)
        response.success, response.unique_id = True, uid
        response.full_node_name = node.get_fully_qualified_name()
        self.get_logger().info(f"loaded {request.package_name}/{request.plugin_name} as {response.full_node_name} "
                               f"(unique_id {uid})")
        return response

    def on_unload(self, request: UnloadNode.Request, response: UnloadNode.Response) -> UnloadNode.Response:
        uid = int(request.unique_id)
        if uid not in self.ids:
            response.success, response.error_message = False, f"No node found with unique_id: {uid}"
        elif uid not in self.loaded:
            response.success = False
            response.error_message = (f"{self.ids[uid].get_fully_qualified_name()} was started with the container "
                                      "(its command line): it ends with the container's run")
        else:
            self.unload(uid)
            response.success = True
        return response

    # --- the work ---------------------------------------------------------------
    def build(self, request: LoadNode.Request) -> Node:
        from rclpy.logging import LoggingSeverity
        from rclpy.parameter import Parameter
        c = find(f"{request.package_name}/{request.plugin_name}" if request.package_name else request.plugin_name,
                 self.known)
        unknown = sorted({a.name for a in request.extra_arguments} - EXTRA_ARGUMENTS)
        if unknown:
            raise ValueError(f"unknown extra argument(s) {unknown}; this container takes {sorted(EXTRA_ARGUMENTS)}")
        args = ["--ros-args"]
        if request.node_name:
            args += ["-r", f"__node:={request.node_name}"]
        if request.node_namespace:
            args += ["-r", f"__ns:={request.node_namespace}"]
        for rule in request.remap_rules:
            args += ["-r", rule]
        params = [Parameter.from_parameter_msg(m) for m in request.parameters]
        names = {n.get_fully_qualified_name() for n in self.ids.values()}
        params_mod.LOADING = "load_node request"
        try:
            node: Node = c.factory()(cli_args=args, use_global_arguments=False, parameter_overrides=params)
        finally:
            params_mod.LOADING = None
        fqn = node.get_fully_qualified_name()
        if fqn in names:
            node.destroy_node()
            raise ValueError(f"a node {fqn} is already in this container: give the new one another "
                             "node_name or namespace")
        if request.log_level:
            node.get_logger().set_level(LoggingSeverity(int(request.log_level)))
        return node

    def unload(self, uid: int) -> None:
        node = self.ids.pop(uid)
        self.loaded.discard(uid)
        name = node.get_fully_qualified_name()
        if self.hot_loop is not None:
            self.hot_loop.remove(node)
        if self.executor is not None:
            self.executor.remove_node(node)
        try:
            closer = getattr(node, "close", None)
            if closer is not None:
                closer()
        finally:
            node.destroy_node()
        self.get_logger().info(f"unloaded {name} (unique_id {uid})")

    def unload_done(self) -> None:
        for uid in [u for u in self.loaded if getattr(self.ids[u], "done", False)]:
            code = int(getattr(self.ids[uid], "exit_code", 0) or 0)
            if code:
                self.get_logger().warning(f"{self.ids[uid].get_fully_qualified_name()} is done with exit code {code}")
            self.unload(uid)

    def close(self) -> None:
        """At the end of the run: the loaded nodes are closed (newest first), as the others are."""
        for uid in sorted(self.loaded, reverse=True):
            self.unload(uid)
