"""Parameters that mean what they say (torsion_ros.params): through rclpy's parameter client, every
node either applies a change at run time (checked as at start-up, then in effect: observed on its
topics) or refuses it with the reason; a parameter that cannot change is read-only in its
descriptor. Before: plant, analyzer, reference, recorder, player, driver and trivial_controller
answered "successful" to every set and ran on the old value."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from torsion_testing import ros_params, wait_for

pytestmark = pytest.mark.ros


class Probe:
    """The test's node: a parameter client of ``target`` and whatever subscriptions a test adds."""

    def __init__(self, ctx, target: str) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter_client import AsyncParameterClient
        self.node = rclpy.create_node("probe", context=ctx)
        self.client = AsyncParameterClient(self.node, target)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)

    def spin_until(self, pred, timeout: float) -> bool:
        return bool(wait_for(pred, timeout, spin=lambda: self.ex.spin_once(timeout_sec=0.02)))

    def ready(self, proc, spawn, timeout: float = 60.0) -> None:
        assert self.spin_until(lambda: self.client.services_are_ready() or proc.poll() is not None, timeout), \
            spawn.log(proc)
        assert proc.poll() is None, spawn.log(proc)

    def call(self, fut):
        assert self.spin_until(fut.done, 20.0)
        return fut.result()

    def set(self, name: str, value):
        from rclpy.parameter import Parameter
        return self.call(self.client.set_parameters([Parameter(name, value=value)])).results[0]

    def get(self, name: str):
        from rclpy.parameter import parameter_value_to_python
        return parameter_value_to_python(self.call(self.client.get_parameters([name])).values[0])

    def descriptors(self) -> dict:
        names = list(self.call(self.client.list_parameters()).result.names)
        return {d.name: d for d in self.call(self.client.describe_parameters(names)).descriptors}

    def close(self) -> None:
        self.ex.remove_node(self.node)
        self.ex.shutdown()
        self.node.destroy_node()


def _refused(res, *words: str) -> None:
    assert not res.successful, res
    for w in words:
        assert w in res.reason, res.reason


def test_plant_joint_states_every_applies_from_the_next_sample(spawn, ros_context):
    """A realtime plant without JointState (joint_states_every 0): set to 10, JointState arrives, one
    for every 10th sample exactly (its stamp k T with k % 10 == 0); a value refused at start-up
    (-1) and a read-only parameter (mode) are refused, and the value stays."""
    from sensor_msgs.msg import JointState

    from torsion_ros import msgs
    plant = spawn("torsion_plant", "plant", ros_args=ros_params(mode="realtime", wait_for_subscribers=0,
                                                           joint_states_every=0, command_timeout_s=60.0))
    p = Probe(ros_context, "plant")
    js: list = []
    p.node.create_subscription(JointState, "joint_states", js.append, 100)
    try:
        p.ready(plant, spawn)
        p.spin_until(lambda: False, 1.0)
        assert js == [], "JointState with joint_states_every 0"
        assert p.set("joint_states_every", 10).successful
        assert p.spin_until(lambda: len(js) >= 20, 30.0), spawn.log(plant)
        ks = [msgs.stamp_ns(m.header.stamp) // 1_000_000 for m in js]   # T = 1 ms: k = stamp / 1 ms
        assert all(k % 10 == 0 for k in ks) and ks == sorted(ks), ks
        assert "set at run time: joint_states_every = 10" in spawn.log(plant)
        _refused(p.set("joint_states_every", -1), "joint_states_every", "must be >= 0")
        _refused(p.set("mode", "lockstep"), "read-only")
        _refused(p.set("control_period_s", 0.002), "read-only")
        assert p.get("joint_states_every") == 10 and p.get("mode") == "realtime"
        d = p.descriptors()
        assert d["mode"].read_only and d["params"].read_only and not d["joint_states_every"].read_only
        assert d["joint_states_every"].additional_constraints.startswith("live: ")
        # an integer where the default is a float, as at start-up
        assert p.set("command_limit", 2).successful and p.get("command_limit") == 2.0
    finally:
        p.close()
    assert spawn.stop(plant) == 0, spawn.log(plant)


def test_trivial_controller_gains_apply_at_the_next_state(spawn, ros_context):
    """offset set at run time: the next Command is the new law; mode (the Command's) is read-only."""
    from torsion_msgs.msg import Command, State
    from torsion_ros import CONTROL_QOS
    ctl = spawn("torsion_plant", "trivial_controller", ros_args=ros_params(kp=1.0, offset=0.25))
    p = Probe(ros_context, "trivial_controller")
    cmds: dict = {}
    spub = p.node.create_publisher(State, "state", CONTROL_QOS)
    p.node.create_subscription(Command, "command", lambda c: cmds.setdefault(c.state_index, c.value), CONTROL_QOS)
    try:
        p.ready(ctl, spawn)
        assert p.spin_until(lambda: spub.get_subscription_count() > 0, 30.0)

        def answer(k: int) -> float:
            for _ in range(200):           # across the DDS match gap: re-send until answered
                spub.publish(State(sample_index=k, dt_s=1e-3, position=[0.5, 0.0], velocity=[0.0, 0.0]))
                if p.spin_until(lambda: k in cmds, 0.1):
                    return cmds[k]
            raise AssertionError(spawn.log(ctl))
        assert answer(0) == pytest.approx(-0.5 + 0.25, abs=1e-12)
        assert p.set("offset", 1.0).successful
        assert answer(1) == pytest.approx(-0.5 + 1.0, abs=1e-12)
        assert p.set("kp", 2).successful                              # integer for a float gain
        assert answer(2) == pytest.approx(-1.0 + 1.0, abs=1e-12)
        _refused(p.set("mode", 1), "read-only")
    finally:
        p.close()
    assert spawn.stop(ctl) == 0


def test_reference_amplitude_applies_at_the_next_sample(spawn, ros_context):
    """A lockstep step reference: amplitude 0.1 -> 0.3 at run time, the next Reference is 0.3 (and the
    start-up check refuses a bad kind live as it does at start-up); lockstep is read-only."""
    from torsion_msgs.msg import Reference, State
    from torsion_ros import CONTROL_QOS
    ref = spawn("torsion_control", "reference", ros_args=ros_params(kind="step", amplitude=0.1))
    p = Probe(ros_context, "reference")
    refs: dict = {}
    spub = p.node.create_publisher(State, "state", CONTROL_QOS)
    p.node.create_subscription(Reference, "reference", lambda r: refs.setdefault(r.sample_index, r.position),
                               CONTROL_QOS)
    try:
        p.ready(ref, spawn)
        assert p.spin_until(lambda: spub.get_subscription_count() > 0, 30.0)

        def answer(k: int) -> float:
            for _ in range(200):
                s = State(sample_index=k, dt_s=1e-3)
                s.header.stamp.sec = k + 1
                spub.publish(s)
                if p.spin_until(lambda: k in refs, 0.1):
                    return refs[k]
            raise AssertionError(spawn.log(ref))
        assert answer(1) == pytest.approx(0.1)
        assert p.set("amplitude", 0.3).successful
        assert answer(2) == pytest.approx(0.3)
        _refused(p.set("kind", "bogus"), "reference:")
        _refused(p.set("lockstep", False), "read-only")
        assert p.get("kind") == "step"
        assert answer(3) == pytest.approx(0.3)
    finally:
        p.close()
    assert spawn.stop(ref) == 0


def test_analyzer_amplitude_applies_from_the_next_point(spawn, ros_context):
    """The probe is the lockstep plant (torsion.sim.PlantSim): amplitude set while point 0 runs, point
    0 keeps 0.05 and point 1 is excited with 0.08 (its Excitation values reach 0.08); the points and
    the progress carry the run's simulated time (State k's stamp k T), not 0. injection is read-only;
    an amplitude the start-up check refuses is refused live."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import DurabilityPolicy, QoSPresetProfiles, ReliabilityPolicy

    from torsion import params as params_mod
    from torsion.model import ChainModel
    from torsion.sim import PlantSim
    from torsion_msgs.msg import Command, Excitation, FrequencyPoint, State, SweepProgress
    from torsion_ros import CONTROL_QOS, LATCHED_QOS, fill_state, msgs
    an = spawn("torsion_control", "analyzer", ros_args=ros_params(
        frequencies_rad_s="100,150", settle_s=0.05, settle_periods=1.0, settle_tol=0.0, measure_periods=2,
        refine=False, amplitude=0.05, linger_s=5.0))
    p = Probe(ros_context, "analyzer")
    sim = PlantSim(ChainModel(params_mod.load("lofaro2008"), "torque"), 1e-3)
    deep = CONTROL_QOS
    cmds: dict = {}
    exc: list = []
    points: list = []
    prog: list = []
    spub = p.node.create_publisher(State, "state", deep)
    p.node.create_subscription(Command, "command", lambda c: cmds.setdefault(c.state_index, c.value), deep)
    p.node.create_subscription(Excitation, "excitation", exc.append, deep)
    p.node.create_subscription(FrequencyPoint, "frequency_point", points.append, deep)
    p.node.create_subscription(SweepProgress, "sweep_progress", prog.append, LATCHED_QOS)
    msg = State(units="oz-in", dt_s=1e-3, motor_current=math.nan, motor_voltage=math.nan)

    def step() -> None:
        k = sim.k
        fill_state(msg, sim.measurement(), electrics=False)
        msg.sample_index = k
        msgs.set_stamp(msg.header.stamp, sim.t_ns)
        for _ in range(100):
            spub.publish(msg)
            if p.spin_until(lambda: k in cmds, 0.2):
                sim.step(cmds[k])
                return
        raise AssertionError(spawn.log(an))
    try:
        p.ready(an, spawn)
        assert p.spin_until(lambda: spub.get_subscription_count() > 0 and len(exc) == 0, 30.0)
        for _ in range(30):                          # point 0 under way
            step()
        assert p.set("amplitude", 0.08).successful
        _refused(p.set("amplitude", -1.0), "amplitude")
        _refused(p.set("injection", "nonsense"), "read-only")
        while len(points) < 2 and sim.k < 5000:
            step()
        assert p.spin_until(lambda: len(points) == 2, 10.0), spawn.log(an)
        p.spin_until(lambda: False, 0.3)
        # a late subscriber as `ros2 topic echo` makes one (sensor_data adapted to the writer: reliable,
        # transient local, depth 5) gets the last progress, and no lost-message event
        q = QoSPresetProfiles.get_from_short_key("sensor_data")
        q.reliability, q.durability = ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL
        late: list = []
        lost: list = []
        p.node.create_subscription(SweepProgress, "sweep_progress", late.append, q,
                                   event_callbacks=SubscriptionEventCallbacks(message_lost=lost.append))
        p.spin_until(lambda: False, 1.0)
    finally:
        p.close()
    assert [pt.amplitude for pt in points] == [0.05, 0.08], points
    by_point: dict = {}
    for e in exc:
        if e.w_rad_s > 0:                  # after the sweep: no point (index 0, w 0, amplitude 0)
            by_point.setdefault(e.point_index, []).append(e)
    assert {e.amplitude for e in by_point[0]} == {0.05}
    assert {e.amplitude for e in by_point[1]} == {0.08}
    peak1 = max(abs(e.value) for e in by_point[1])
    assert 0.075 < peak1 <= 0.08 + 1e-12, peak1
    # stamps: the run's (simulated) time of the sample at which each was published
    last_ns = (sim.k - 1) * 1_000_000
    for pt in points:
        t = msgs.stamp_ns(pt.header.stamp)
        assert 0 < t <= last_ns and t % 1_000_000 == 0, t
    ts = [msgs.stamp_ns(m.header.stamp) for m in prog]
    assert ts and ts == sorted(ts) and ts[-1] > 0, ts
    assert [m.phase for m in late] == ["done"] and late[0].header.stamp == prog[-1].header.stamp, late
    assert lost == []
    assert spawn.stop(an) == 0


# the player is not here: its playback runs inside one timer callback, so it serves no parameter
# service while it plays (its parameters are read-only in its descriptors all the same)
@pytest.mark.parametrize("node", ["recorder", "rig_driver", "p_controller"])
def test_what_cannot_change_is_read_only_and_refused(spawn, ros_context, tmp_path, node):
    """Nodes whose parameters are fixed once they run (a bag being written or played, serial ports
    opened, a law built): every parameter's descriptor says read_only (the controller's ``enabled``
    excepted), a set is refused with the reason, and the value stays."""
    from ament_index_python.packages import get_package_share_directory
    if node == "recorder":
        proc = spawn("torsion_control", "recorder", ros_args=ros_params(bag=tmp_path / "bag"))
        name, value = "bag", str(tmp_path / "other")
    elif node == "rig_driver":
        ports = {k: str(tmp_path / f"no-such-{k}") for k in ("motor_port", "load_port", "drive_port")}
        proc = spawn("torsion_rig_driver", "driver", ros_args=ros_params(**ports))
        name, value = "duty_limit", 0.5
    else:
        proc = spawn("torsion_control", "p_controller", ros_args=[
            "--params-file", str(Path(get_package_share_directory("torsion_control")) / "config" / "p.yaml")])
        name, value = "kp", 5.0
    p = Probe(ros_context, node)
    try:
        p.ready(proc, spawn)
        before = p.get(name)
        _refused(p.set(name, value), "read-only", name)
        assert p.get(name) == before
        d = p.descriptors()
        live = {"enabled"} if node == "p_controller" else set()
        own = {k: v for k, v in d.items() if k not in ("use_sim_time", "start_type_description_service")
               and not k.startswith("qos_overrides")}
        assert {k for k, v in own.items() if not v.read_only} == live, own
    finally:
        p.close()
    spawn.stop(proc)


def test_a_start_up_refusal_names_the_file_and_section(spawn, tmp_path):
    """Issue 18: a value refused at start-up names where it came from (file and section, or -p)."""
    pf = tmp_path / "run.yaml"
    pf.write_text("/**:\n  ros__parameters:\n    mode: torque\n")
    plant = spawn("torsion_plant", "plant", ros_args=["--params-file", str(pf)])
    assert plant.wait(60) == 2
    fatal = [ln for ln in spawn.log(plant).splitlines() if "[FATAL]" in ln]
    assert fatal == [f"[FATAL] parameter 'mode' ({pf}, section /**) must be lockstep or realtime, got 'torque'"], fatal
    an = spawn("torsion_control", "analyzer", ros_args=["-p", "w_max_rad_s:=5000.0"])
    assert an.wait(60) == 2
    fatal = [ln for ln in spawn.log(an).splitlines() if "[FATAL]" in ln]
    assert len(fatal) == 1 and "w_max_rad_s (-p w_max_rad_s:=5000.0)" in fatal[0], spawn.log(an)
