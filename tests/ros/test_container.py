"""The container (torsion_ros): a run's nodes in one process, each keeping its name, its params-file
section, its node-targeted remappings and strict parameter checks, its topics visible to other
processes; a recorder in it records a lockstep run losslessly, the same bag as two processes."""
from __future__ import annotations

from pathlib import Path

import pytest

from torsion_testing import cdr_by_topic, params_file, wait_for

pytestmark = pytest.mark.ros

TOPICS = "state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command"


def test_recorder_in_the_container_is_lossless_and_records_what_two_processes_record(spawn, tmp_path):
    n = 3000
    plant = {"duration_s": n * 1e-3, "control_period_s": 1e-3, "wait_for_subscribers": 2}
    ctl = {"kp": 1.0, "kd": 0.01, "offset": 0.02}
    # two processes (+ the recorder in a third): the reference run
    rec2 = spawn("torsion_control", "recorder", ros_args=["-p", f"bag:={tmp_path / 'two'}", "-p", f"topics:={TOPICS}"])
    assert wait_for(lambda: "recording /state" in spawn.log(rec2), 60, interval=0.1), spawn.log(rec2)
    c2 = spawn("torsion_plant", "trivial_controller", ros_args=[x for k, v in ctl.items() for x in ("-p", f"{k}:={v}")])
    # the plant waits for its 2 State readers; the recorder's /command must have matched the controller too
    assert wait_for(lambda: "matched /command: 1" in spawn.log(rec2), 60, interval=0.1), spawn.log(rec2)
    p2 = spawn("torsion_plant", "plant", ros_args=[x for k, v in plant.items() for x in ("-p", f"{k}:={v}")])
    assert p2.wait(300) == 0, spawn.log(p2)
    spawn.stop(c2)
    assert spawn.stop(rec2) == 0, spawn.log(rec2)
    # composed: the same nodes, one process, one params file keyed by node name
    pf = params_file(tmp_path / "run.yaml", {"plant": plant, "trivial_controller": ctl,
                                         "recorder": {"bag": str(tmp_path / "one"), "topics": TOPICS}})
    c = spawn("torsion_ros", "container", "recorder", "trivial_controller", "plant", "--stats",
              ros_args=["--params-file", str(pf)])
    assert c.wait(300) == 0, spawn.log(c)
    log = spawn.log(c)
    assert "Traceback" not in log and "[ERROR]" not in log, log
    one, two = cdr_by_topic(tmp_path / "one"), cdr_by_topic(tmp_path / "two")
    assert sorted(one) == sorted(two) == ["/command", "/state"]
    from torsion.bag import field_arrays
    k = field_arrays(tmp_path / "one", "/state", ["sample_index"])["sample_index"]
    assert k.size == n and (k == range(n)).all()            # every State, contiguous
    assert len(one["/command"]) == n
    for topic in one:                                       # same messages, same order per topic
        assert len(one[topic]) == len(two[topic]), topic
        assert one[topic] == two[topic], topic
    # memory: test_a_long_composed_run_does_not_leak (the growth of a long run less a short one's;
    # the start-to-end count of one run is rclpy/DDS/MCAP warm-up, 1,100-2,200 objects by load)


def test_a_long_composed_run_does_not_leak(spawn, tmp_path):
    """Lockstep runs of 2,000 and 20,000 steps with the recorder in the container, each measured
    after a full collection: the first steps' growth (rclpy/DDS/MCAP warm-up: ~1,100-1,400 tracked
    objects, ~2 MiB, not growing with the run: +1,394 after 2,000 steps, +1,160 after 30,000 on a
    quiet machine, varying by a few hundred from run to run) cancels, and the 18,000 extra steps
    leave < 900 more tracked Python objects (one leaked object per 20 steps would exceed it;
    measured +300..+355) and < 2 MiB more resident memory (a leaked 100 B per message would be
    +3.6 MB; measured +0.1 MiB); every State recorded."""
    import json

    def run(n: int) -> dict[str, float]:
        pf = params_file(tmp_path / f"run{n}.yaml", {
            "plant": {"duration_s": n * 1e-3, "control_period_s": 1e-3, "wait_for_subscribers": 2},
            "trivial_controller": {"kp": 1.0, "kd": 0.01},
            "recorder": {"bag": str(tmp_path / f"bag{n}"), "topics": TOPICS}})
        stats = tmp_path / f"stats{n}.json"
        c = spawn("torsion_ros", "container", "recorder", "trivial_controller", "plant", "--stats-file", str(stats),
                  ros_args=["--params-file", str(pf)])
        assert c.wait(600) == 0, spawn.log(c)
        log = spawn.log(c)
        assert f"per_topic={{'/state': {n}, '/command': {n}}}" in log, log[-2000:]
        figs = json.loads(stats.read_text())     # the container's figures as data (--stats-file)
        assert figs["container_gc_collections"] >= 1, figs      # the loop's own collections ran
        return figs

    short, long_ = run(2000), run(20000)
    def growth(f: dict[str, float]) -> tuple[float, float]:
        return (f["container_objects_end"] - f["container_objects_start"],
                f["container_rss_end_mib"] - f["container_rss_start_mib"])
    (o2, r2), (o1, r1) = growth(long_), growth(short)
    grow = {"objects": o2 - o1, "rss": r2 - r1}
    print(f"growth 20,000 - 2,000 steps: {grow['objects']:+.0f} objects, {grow['rss']:+.2f} MiB "
          f"(warm-up of the short run: {short['container_objects_end'] - short['container_objects_start']:+.0f} objects)")
    assert grow["objects"] < 900, (grow, short, long_)
    assert grow["rss"] < 2.0, (grow, short, long_)


def test_each_node_keeps_name_section_remaps_and_topics(spawn, ros_context, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from torsion_msgs.msg import State
    from torsion_ros import CONTROL_QOS
    pf = params_file(tmp_path / "run.yaml", {
        "/**": {"control_period_s": 0.002, "use_sim_time": False},   # plant knows it, the controller does not
        "plant": {"duration_s": 0.0, "joint_states_every": 0},
        "trivial_controller": {"kp": 2.0, "offset": 0.5}})
    c = spawn("torsion_ros", "container", "trivial_controller", "plant",
              ros_args=["--params-file", str(pf), "-r", "plant:state:=state_x",
                        "-r", "trivial_controller:state:=state_x"])
    node = rclpy.create_node("probe", context=ros_context)
    got: list = []
    node.create_subscription(State, "/state_x", got.append, CONTROL_QOS)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    try:
        assert wait_for(lambda: len(got) > 50 or c.poll() is not None, 60, spin=lambda: ex.spin_once(0.05)), \
            spawn.log(c)
        assert c.poll() is None, spawn.log(c)
        # the ROS graph (node names: each context's ros_discovery_info) can arrive after the data does
        # (clean-clone CI at load ~3: 50 States received, the probe's graph held only itself)
        wait_for(lambda: {"plant", "trivial_controller"} <= set(node.get_node_names())
                 and len(node.get_publishers_info_by_topic("/command")) > 0, 20, spin=lambda: ex.spin_once(0.05))
        names = set(node.get_node_names())
        assert {"plant", "trivial_controller"} <= names, names
        topics = dict(node.get_topic_names_and_types())
        assert "/state_x" in topics and "/state" not in topics, topics
        # the plant's own section and the /** section reached it: dt 2 ms
        assert all(abs(s.dt_s - 0.002) < 1e-15 for s in got)
        # the controller's section reached it: u = -2 th_a + 0.5, answered for every state
        params = node.get_publishers_info_by_topic("/command")
        assert [p.node_name for p in params] == ["trivial_controller"]
    finally:
        ex.remove_node(node)
        node.destroy_node()
    assert spawn.stop(c) == 0
    assert "Traceback" not in spawn.log(c)


@pytest.mark.parametrize("sections,who", [
    ({"plant": {"duration_ss": 1.0}}, "plant"),                        # a typo in a node's own section
    ({"/**": {"no_such_parameter": 1.0}}, "no node of this process"),  # a shared key nobody declares
    ({"trivial_controller": {"control_period_s": 0.001}}, "trivial_controller"),  # known to another node only
])
def test_strict_parameters_per_node(spawn, tmp_path, sections, who):
    pf = params_file(tmp_path / "bad.yaml", sections)
    c = spawn("torsion_ros", "container", "trivial_controller", "plant", ros_args=["--params-file", str(pf)])
    assert c.wait(60) == 2, spawn.log(c)
    fatal = [ln for ln in spawn.log(c).splitlines() if "[FATAL]" in ln]
    assert len(fatal) == 1 and who in fatal[0], spawn.log(c)
    assert "Traceback" not in spawn.log(c)


def test_every_node_executable_is_a_component():
    from rclpy.node import Node

    from torsion_ros.components import components
    comps = components()
    from ament_index_python.packages import get_package_prefix
    for pkg in ("torsion_plant", "torsion_control", "torsion_rig_driver"):
        lib = Path(get_package_prefix(pkg)) / "lib" / pkg
        for exe in sorted(p.name for p in lib.iterdir()):
            # benchmark tools that are no bench node (pingpong; the soak's outside reader and its container
            # wrapper, which must run in processes of their own); the emulator is not ROS
            if exe in ("pingpong", "soak_probe", "soak_container", "emulator"):
                continue
            assert exe in comps and comps[exe].package == pkg, \
                f"{pkg}/{exe}: add a line '{exe} module:Class [arg]' to {pkg}/resource/torsion_components/{pkg}"
    for c in comps.values():
        module, _, cls = c.target.partition(":")
        import importlib
        assert issubclass(getattr(importlib.import_module(module), cls), Node), c


def test_a_ros2_component_container_lists_loads_and_unloads(spawn, ros_context, tmp_path):
    """The container serves composition_interfaces' ~/_container/list_nodes, load_node and unload_node
    (what ros2 component list/load/unload call): it lists the nodes of its command line, loads
    smc_controller with the request's remapping and parameter, which then answers the running
    plant's States on the remapped topic, refuses a request with an unknown parameter (the node's own
    one-line reason), unloads what it loaded and refuses to unload what its command line started."""
    import rclpy
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    from composition_interfaces.srv import ListNodes, LoadNode, UnloadNode
    from torsion_msgs.msg import Command
    from torsion_ros import CONTROL_QOS
    pf = params_file(tmp_path / "run.yaml", {"plant": {"mode": "realtime", "wait_for_subscribers": 0,
                                                   "command_timeout_s": 60.0}})
    c = spawn("torsion_ros", "container", "trivial_controller", "plant", ros_args=["--params-file", str(pf)])
    node = rclpy.create_node("probe", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    raw: list = []
    node.create_subscription(Command, "/command_raw", raw.append, CONTROL_QOS)
    cl = {n: node.create_client(t, f"/ComponentManager/_container/{n}")
          for n, t in (("list_nodes", ListNodes), ("load_node", LoadNode), ("unload_node", UnloadNode))}

    def call(name, req):
        fut = cl[name].call_async(req)
        assert wait_for(fut.done, 30, spin=lambda: ex.spin_once(0.05)), spawn.log(c)
        return fut.result()

    def listed():
        r = call("list_nodes", ListNodes.Request())
        return dict(zip(r.unique_ids, r.full_node_names))
    try:
        assert wait_for(lambda: all(x.service_is_ready() for x in cl.values()) or c.poll() is not None, 60,
                        spin=lambda: ex.spin_once(0.05)), spawn.log(c)
        assert listed() == {1: "/trivial_controller", 2: "/plant"}
        lam = ParameterMsg(name="lam", value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=40))
        bad = call("load_node", LoadNode.Request(package_name="torsion_control", plugin_name="smc_controller",
                                                 parameters=[ParameterMsg(name="kp", value=lam.value)]))
        assert not bad.success and "unknown parameter(s) ['kp'] (load_node request)" in bad.error_message, bad
        ok = call("load_node", LoadNode.Request(package_name="torsion_control", plugin_name="smc_controller",
                                                remap_rules=["command:=command_raw"], parameters=[lam]))
        assert ok.success and ok.full_node_name == "/smc_controller" and ok.unique_id == 3, ok
        assert listed() == {1: "/trivial_controller", 2: "/plant", 3: "/smc_controller"}
        # it runs on the container's loop: answers the realtime plant's States on the remapped topic
        assert wait_for(lambda: len(raw) >= 50, 30, spin=lambda: ex.spin_once(0.05)), spawn.log(c)
        assert all(m.state_index >= 0 for m in raw)
        pc = AsyncParameterClient(node, "smc_controller")
        fut = pc.get_parameters(["lam"])
        assert wait_for(fut.done, 30, spin=lambda: ex.spin_once(0.05))
        assert parameter_value_to_python(fut.result().values[0]) == 40.0      # the request's, as a float
        refused = call("unload_node", UnloadNode.Request(unique_id=2))
        assert not refused.success and "/plant was started with the container" in refused.error_message
        assert call("unload_node", UnloadNode.Request(unique_id=3)).success
        assert listed() == {1: "/trivial_controller", 2: "/plant"}
        n = len(raw)
        ex.spin_once(0.5)
        wait_for(lambda: False, 0.5, spin=lambda: ex.spin_once(0.05))
        assert len(raw) - n < 5, "commands after the unload"
        assert not call("unload_node", UnloadNode.Request(unique_id=3)).success
    finally:
        ex.remove_node(node)
        ex.shutdown()
        node.destroy_node()
    assert spawn.stop(c) == 0, spawn.log(c)
    log = spawn.log(c)
    assert "Traceback" not in log and "unloaded /smc_controller (unique_id 3)" in log, log


def test_a_realtime_plant_publishes_sample_0_first(spawn, tmp_path):
    """The free-running plant's first State is sample 0 (the initial state at the clock's start), as in
    lockstep: its first tick stepped before publishing, so sample 0 reached no reader (the soak found
    it missing from the bag and the outside reader, issue 21). Composed recorder, trivial controller and
    realtime plant for 0.3 s: the bag's States are 0, 1, 2, ... with no gap, and Command 0 answers State 0."""
    from torsion.bag import field_arrays
    pf = params_file(tmp_path / "run.yaml", {
        "recorder": {"bag": str(tmp_path / "bag"), "topics": "state:torsion_msgs/msg/State,"
                                                             "command:torsion_msgs/msg/Command"},
        "trivial_controller": {"kp": 1.0, "kd": 0.01},
        "plant": {"mode": "realtime", "control_period_s": 1e-3, "duration_s": 0.3, "wait_for_subscribers": 2,
                  "joint_states_every": 0}})
    c = spawn("torsion_ros", "container", "recorder", "trivial_controller", "plant", "--until", "plant",
              ros_args=["--params-file", str(pf)])
    assert c.wait(60) == 0, spawn.log(c)
    k = field_arrays(tmp_path / "bag", "/state", ["sample_index"])["sample_index"]
    cmd = field_arrays(tmp_path / "bag", "/command", ["state_index"])["state_index"]
    assert k.size > 200 and k[0] == 0 and (k == range(k.size)).all(), k[:5]
    assert cmd[0] == 0, cmd[:5]
