"""Component container: a run's nodes in one process, on one hot loop (ROS 2 composition).

    ros2 run torsion_ros container recorder analyzer smc_controller plant \\
        --ros-args --params-file run.yaml -r smc_controller:command:=command_raw

The ROS 2 answer to a node graph that is too slow across processes is composition: several
nodes in one container process, each keeping its name, parameters, remappings and topics
(rclcpp_components' ``component_container``; ``ros2 run`` of a node's own executable is the
same node in a process of its own). This is that for the bench's Python nodes:

- the nodes are the bench's components (``torsion_ros.components``: the executables'
  names, ``--list`` prints them), built in the order given: list them in data-flow order
  (a recorder first so it misses nothing; the plant last, so it starts once its readers
  exist), then one loop pass carries a whole lockstep step;
- each node reads its own section of a standard params file (keyed by node name, exactly
  as ``--ros-args --params-file`` for a node of its own), takes its node-targeted
  remappings (``-r plant:command:=cmd``; a plain ``-r from:=to`` reaches every node) and
  keeps its strict parameter check (``torsion_ros.params.Composition``: a ``/**`` section
  or ``-p`` reaches every node, and is an error only when no node of the process knows it);
- topics are real DDS topics (Fast DDS delivers between nodes of one process without a
  system call: intra-process delivery); ``ros2 topic echo``, a recorder in another process
  or Foxglove see them as from any node;
- one hot loop serves every node (``torsion_ros.loop``: take what is ready without
  blocking, then wait; garbage collection managed: see there).

It is a ROS 2 component container too: a node ``ComponentManager`` (``--name`` renames it) serves
composition_interfaces' ``~/_container/load_node``, ``unload_node`` and ``list_nodes``, as
rclcpp_components' containers do, so ``ros2 component list`` shows the container's nodes and

    ros2 component load /ComponentManager torsion_control smc_controller -r command:=command_raw -p kp:=2.0

adds one to the running container (``torsion_ros.manager``): built with the request's name, namespace, remappings and parameters only (the container's own
command line does not reach it, as in rclcpp's containers), on the same hot loop from the next
pass. A loaded node that is done is unloaded; ``ros2 component unload`` unloads one (the nodes
named on the command line stay until the run ends). ``container`` with no node names starts
empty and runs until stopped.

The run ends when the first node is done (``--until any``: the plant's ``duration_s``, the
analyzer's sweep), when every node is (``--until all``) or the named ones are
(``--until plant,analyzer``), or on SIGINT/SIGTERM (exit 0). Exit status: the first node's
non-zero exit code, else 0; a bad parameter of any node: 2. ``--stats`` prints, at the end,
the loop's garbage collections and the process's memory (``container_rss_start_mib=``
``container_rss_end_mib=``, ``container_objects_start=`` ...); ``--stats-file FILE`` also writes
them as JSON (numbers; what the benchmarks read).
"""
from __future__ import annotations

import argparse
import gc
import resource
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rclpy.node import Node

from torsion_ros import params as params_mod
from torsion_ros.components import components, find
from torsion_ros.runner import run_nodes


def _rss_mib() -> float:
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * resource.getpagesize() / 2**20
    except OSError:
        return float("nan")


def parse(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    """(container options, the ROS arguments): everything from ``--ros-args`` on is ROS's."""
    own, ros = argv, []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        own, ros = argv[:i], argv[i:]
    p = argparse.ArgumentParser(prog="container", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Then --ros-args ... as for any ROS 2 node (see the module docstring).")
    p.add_argument("nodes", nargs="*", help="components to run, in data-flow order (names as the executables')")
    p.add_argument("--until", default="any", help="any (default) | all | comma-separated node names")
    p.add_argument("--list", action="store_true", help="list the components and exit")
    p.add_argument("--stats", action="store_true", help="print loop and memory figures at the end")
    p.add_argument("--stats-file", default="", help="also write them to this JSON file (implies --stats)")
    p.add_argument("--name", default="ComponentManager",
                   help="name of the container's manager node (serves ~/_container/load_node ...)")
    opts = p.parse_args(own)
    opts.stats = opts.stats or bool(opts.stats_file)
    return opts, ros


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    opts, ros = parse(argv)
    known = components()
    if opts.list:
        for name, c in sorted(known.items()):
            print(f"{name:20s} {c.package}  {c.target} {' '.join(c.args)}".rstrip())
        return 0
    try:
        factories = [find(n, known).factory() for n in opts.nodes]
    except (ValueError, ImportError, AttributeError) as err:
        print(f"[FATAL] container: {err}", file=sys.stderr, flush=True)
        return 2
    from torsion_ros.manager import ComponentManager
    holder: list[ComponentManager] = []

    def manager() -> ComponentManager:
        holder.append(ComponentManager(opts.name, known))
        return holder[0]
    factories.insert(0, manager)
    comp = params_mod.Composition(ros)
    params_mod.COMPOSITION = comp
    until = opts.until
    if until == "any":
        def ended(nodes: list[Node]) -> bool:
            return any(getattr(n, "done", False) for n in nodes)
    elif until == "all":
        def ended(nodes: list[Node]) -> bool:
            return all(getattr(n, "done", False) for n in nodes[1:]) and len(nodes) > 1
    else:
        names = {x.strip() for x in until.split(",") if x.strip()}

        def ended(nodes: list[Node]) -> bool:
            return all(getattr(n, "done", False) for n in nodes if n.get_name() in names)
    start: dict[str, Any] = {}

    def built(nodes: list[Node]) -> None:
        if until not in ("any", "all"):
            missing = names - {n.get_name() for n in nodes}
            if missing:
                raise ValueError(f"container: --until names {sorted(missing)}, not nodes of this container "
                                 f"({', '.join(n.get_name() for n in nodes)})")
        comp.check()
        holder[0].started_with(nodes[1:])
        if opts.stats:
            gc.collect()
            start.update(rss=_rss_mib(), objects=len(gc.get_objects()))

    def finished(nodes: list[Node], stats: dict[str, Any]) -> None:
        if opts.stats:
            gc.collect()
            figures = {"container_rss_start_mib": start["rss"], "container_rss_end_mib": _rss_mib(),
                       "container_objects_start": start["objects"], "container_objects_end": len(gc.get_objects()),
                       **{f"container_{k}": v for k, v in stats.items()}}
            print(" ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in figures.items()),
                  flush=True)
            if opts.stats_file:
                from torsion.jsonio import write_json_atomic
                write_json_atomic(opts.stats_file, figures)

    try:
        return run_nodes(factories, [sys.argv[0], *ros], until=ended, built=built, finished=finished)
    finally:
        params_mod.COMPOSITION = None
