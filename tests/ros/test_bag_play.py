"""The player node over DDS: /clock from the bag drives a use_sim_time node at the original (or scaled)
timing; a recorded lockstep sweep played back into the offline Bode path gives the same frequency
response as the live one (and as the bag read directly)."""
from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from torsion_testing import ros_params

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "core" / "bag"))

from bagmsgs import wait_for  # noqa: E402

pytestmark = pytest.mark.ros

#: a recorder starved of CPU loses what keep-last(100) writers no longer hold; as root, raise its priority
NICE = {"niceness": -10} if os.geteuid() == 0 else {}

T0_NS = 1_700_000_000_000_000_000
DT_NS = 10_000_000


def _synthetic_bag(path, n=100):
    from bagmsgs import make_types, state_cdr

    from torsion.bag import BagWriter
    types = make_types()
    sent = []
    with BagWriter(path, types=types) as w:
        w.add_topic("/state", "torsion_msgs/msg/State")
        for k in range(n):
            c = state_cdr(types, k)
            w.write("/state", T0_NS + k * DT_NS, c)
            sent.append(c)
    return sent


@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_clock_drives_a_use_sim_time_node(spawn, ros_context, tmp_path, rate):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    from torsion_msgs.msg import State

    bag = tmp_path / "synthetic"
    n = 100
    sent = _synthetic_bag(bag, n)
    node = rclpy.create_node("sim_time_consumer", context=ros_context,
                             parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)])
    got: list[tuple[bytes, int, float]] = []  # (cdr, node's sim time at receipt, wall time)
    node.create_subscription(State, "/replay/state",
                             lambda b: got.append((b, node.get_clock().now().nanoseconds, time.monotonic())),
                             QoSProfile(depth=1000), raw=True)
    clocks: list[int] = []
    node.create_subscription(Clock, "/clock", lambda c: clocks.append(c.clock.sec * 10**9 + c.clock.nanosec),
                             QoSProfile(depth=1000))  # deep: this test's own reader must not drop any
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    player = spawn("torsion_control", "player",
                   ros_args=ros_params(bag=str(bag), rate=rate, remap="/state:/replay/state", wait_for_subscribers_s=20.0,
                                 clock_period_s=0.01, start_delay_s=1.0))
    # start_delay_s: the player sees this test's reader before this reader has matched the player's writer;
    # messages sent in between reach the reader late, in one burst (reliable resend), which is no pacing
    # (clean-clone CI: 100 messages at rate 2 spanned 0.167 s of 0.495 s)
    try:
        ok = wait_for(lambda: len(got) >= n or player.poll() is not None, 60, spin=lambda: ex.spin_once(timeout_sec=0.01))
        wait_for(lambda: len(got) >= n, 2, spin=lambda: ex.spin_once(timeout_sec=0.01))
        assert ok and len(got) == n, (len(got), spawn.log(player))
        assert player.wait(20) == 0, spawn.log(player)
        assert f"played_messages={n}" in spawn.log(player)
        assert [g[0] for g in got] == sent  # raw bytes out as recorded
        sim = np.array([g[1] for g in got], dtype=np.int64)
        logged = T0_NS + np.arange(n, dtype=np.int64) * DT_NS
        # the node's clock is the bag's, not the wall clock: inside the bag's span, never going back, and
        # at the end exactly the last bag time (callbacks may run late on a loaded machine, so a message's
        # callback can see a later /clock than its own log time)
        assert np.all((sim >= T0_NS) & (sim <= logged[-1])) and np.all(np.diff(sim) >= 0)
        assert node.get_clock().now().nanoseconds == logged[-1]
        assert np.all(np.diff(clocks) > 0) and clocks[0] == T0_NS and clocks[-1] == logged[-1]
        assert np.all(np.diff(clocks) <= DT_NS)  # one /clock per 10 ms of bag time at least
        # wall pacing: original timing / rate
        wall = got[-1][2] - got[0][2]
        assert wall == pytest.approx((n - 1) * DT_NS / 1e9 / rate, rel=0.25), (wall, spawn.log(player))
    finally:
        ex.shutdown()
        node.destroy_node()


def test_recorded_sweep_replayed_gives_the_live_frequency_response(spawn, ros_context, tmp_path):
    """Open-loop stepped sine on the lockstep plant, driven from this process (the 'live' analyzer);
    recorder -> bag -> (a) offline recompute from the bag, (b) player -> this process -> recompute."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile

    from torsion.fr.offline import recompute, recompute_bag
    from torsion_msgs.msg import Command, Excitation, State
    from torsion_ros import CONTROL_QOS

    T = 1e-3
    amp = 0.02
    points = [(2 * math.pi / (50 * T), 50), (2 * math.pi / (80 * T), 80)]  # w, samples per period
    settle, measure = 2, 4  # periods
    plan = []  # per sample k: (point index, w, k0, measuring)
    for i, (w, per) in enumerate(points):
        k0 = len(plan)
        plan += [(i, w, k0, j >= settle * per) for j in range((settle + measure) * per)]
    n = len(plan)

    bag = tmp_path / "sweep"
    rec = spawn("torsion_control", "recorder",
                ros_args=ros_params(bag=str(bag), discovery_period_s=0.05, stats_period_s=0.05, **NICE,
                              topics="state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command,"
                                     "excitation:torsion_msgs/msg/Excitation"))
    plant = spawn("torsion_plant", "plant", ros_args=ros_params(duration_s=n * T, control_period_s=T, joint_states_every=0))
    node = rclpy.create_node("live_sweep", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    cpub = node.create_publisher(Command, "command", CONTROL_QOS)
    epub = node.create_publisher(Excitation, "excitation", CONTROL_QOS)
    live = {"state": [], "command": [], "excitation": []}
    gate = {"open": False, "pending": []}

    def answer(s):
        k = s.sample_index
        if k >= n or any(k == x[0] for x in live["state"]):
            return
        i, w, k0, meas = plan[k]
        u = amp * math.sin(w * (k - k0) * T)
        live["state"].append((k, s.dt_s, s.position[0]))
        live["command"].append((k, u))
        live["excitation"].append((k, 0, i, w, amp, u, meas))
        e = Excitation(sample_index=k, injection=Excitation.INJECT_PLANT_INPUT, point_index=i, w_rad_s=w,
                       amplitude=amp, value=u, measuring=meas)
        e.header.stamp = s.header.stamp
        epub.publish(e)
        c = Command(state_index=k, mode=Command.MODE_TORQUE, value=u)
        c.header.stamp = s.header.stamp
        cpub.publish(c)

    def on_state(s):
        (answer(s) if gate["open"] else gate["pending"].append(s))

    node.create_subscription(State, "state", on_state, CONTROL_QOS)
    try:
        import re
        log = lambda: spawn.log(rec)  # noqa: E731
        got_any = lambda: any(int(x) > 0 for x in re.findall(r"recorded (\d+) messages", log()))  # noqa: E731
        # both ends of every pair matched: the recorder's side (its log), this process's writers (their
        # subscriber counts) and the plant's writer (the recorder has received a State)
        assert wait_for(lambda: all(f"matched /{t}: 1 publisher(s)" in log() for t in ("state", "command", "excitation"))
                        and cpub.get_subscription_count() >= 2 and epub.get_subscription_count() >= 1
                        and got_any() and gate["pending"],
                        30, spin=lambda: ex.spin_once(timeout_sec=0.01)), log()
        gate["open"] = True
        answer(gate["pending"][-1])
        assert wait_for(lambda: plant.poll() is not None, 120, spin=lambda: ex.spin_once(timeout_sec=0.01))
        time.sleep(0.5)
    finally:
        ex.shutdown()
        node.destroy_node()
    assert plant.returncode == 0, spawn.log(plant)
    assert spawn.stop(rec) == 0, spawn.log(rec)

    def arrays(st, cm, exc):
        st, cm, exc = np.array(st, float), np.array(cm, float), np.array(exc, float)
        return ({"sample_index": exc[:, 0].astype(np.int64), "injection": exc[:, 1].astype(int),
                 "point_index": exc[:, 2].astype(np.int64), "w_rad_s": exc[:, 3], "amplitude": exc[:, 4],
                 "value": exc[:, 5], "measuring": exc[:, 6].astype(bool)},
                {"state_index": cm[:, 0].astype(np.int64), "value": cm[:, 1]},
                {"sample_index": st[:, 0].astype(np.int64), "dt_s": st[:, 1], "position[0]": st[:, 2]})

    live_fr = recompute(*arrays(live["state"], live["command"], live["excitation"]))
    bag_fr = recompute_bag(bag)
    assert len(live_fr["points"]) == len(points)

    # (b) play the bag as fast as possible into this process, on other topic names
    node = rclpy.create_node("replay_sweep", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    deep = QoSProfile(depth=5000)
    rep = {"state": [], "command": [], "excitation": []}
    node.create_subscription(State, "/replay/state", lambda s: rep["state"].append(
        (s.sample_index, s.dt_s, s.position[0])), deep)
    node.create_subscription(Command, "/replay/command", lambda c: rep["command"].append((c.state_index, c.value)), deep)
    node.create_subscription(Excitation, "/replay/excitation", lambda e: rep["excitation"].append(
        (e.sample_index, e.injection, e.point_index, e.w_rad_s, e.amplitude, e.value, e.measuring)), deep)
    player = spawn("torsion_control", "player",
                   ros_args=ros_params(bag=str(bag), rate=0.0, wait_for_subscribers_s=20.0, publish_clock=False,
                                 remap="/state:/replay/state,/command:/replay/command,/excitation:/replay/excitation"))
    try:
        assert wait_for(lambda: all(len(v) >= n for v in rep.values()), 60,
                        spin=lambda: ex.spin_once(timeout_sec=0.01)), ({k: len(v) for k, v in rep.items()},
                                                                       spawn.log(player))
    finally:
        ex.shutdown()
        node.destroy_node()
    replay_fr = recompute(*arrays(rep["state"], rep["command"], rep["excitation"]))

    for other in (bag_fr, replay_fr):
        for a, b in zip(live_fr["points"], other["points"]):
            assert a["w_rad_s"] == b["w_rad_s"]
            assert a["gain_db"] == pytest.approx(b["gain_db"], abs=1e-12)
            assert a["phase_deg"] == pytest.approx(b["phase_deg"], abs=1e-12)
            assert a["periods"] == b["periods"] == measure
