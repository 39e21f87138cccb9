"""The plant node over DDS: a separate plant process, the test as the controller node."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
import scipy.optimize

from torsion_testing import executable

pytestmark = pytest.mark.ros

EXECUTABLES = [("torsion_plant", "plant"), ("torsion_plant", "trivial_controller"), ("torsion_plant", "pingpong")]


@pytest.mark.parametrize("pkg, exe", EXECUTABLES)
def test_get_package_prefix_finds_executable(pkg, exe):
    path = executable(pkg, exe)
    assert path.is_file() and path.stat().st_mode & 0o111, path


class Driver:
    """In-process controller: answers State k with command_for(k, state)."""

    def __init__(self, ctx, command_for, mode=0):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from torsion_msgs.msg import Command, State
        from torsion_ros import CONTROL_QOS
        self.node = rclpy.create_node("test_driver", context=ctx)
        self.pub = self.node.create_publisher(Command, "command", CONTROL_QOS)
        self.states: list = []
        self.written_s: list[float] = []     # each State's DDS source timestamp: when the plant wrote it, s
        self.answered_s = math.nan           # system time just before the last command's write, s
        self.command_for, self.mode, self.Command = command_for, mode, Command
        self.answer = True
        self.resent = 0
        self.last_command = None
        self.node.create_subscription(State, "state", self.on_state, CONTROL_QOS)
        from sensor_msgs.msg import JointState
        self.joint_states: list = []
        self.node.create_subscription(JointState, "joint_states", self.joint_states.append, 100)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)

    def on_state(self, s, info):
        if self.states and s.sample_index == self.states[-1].sample_index and self.answer:
            # a lockstep plant re-sends the State it waits on when no answer came within its
            # command_timeout_s (an answer lost at the DDS match, a stalled host): the same
            # sample, answered again, not a new one
            self.resent += 1
            self.pub.publish(self.last_command)
            return
        self.states.append(s)
        self.written_s.append(info["source_timestamp"] * 1e-9)
        if self.answer:
            mode, value, index = self.command_for(s)
            self.answered_s = time.time()    # before the write: the plant cannot have it earlier
            self.last_command = self.Command(state_index=index, mode=mode, value=value)
            self.pub.publish(self.last_command)

    def spin_until(self, pred, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end and not pred():
            self.ex.spin_once(timeout_sec=0.05)
        return pred()

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()


def run_plant(spawn, ros_context, command_for, n, params=None, timeout=60.0):
    pp = {"duration_s": 0.0, **(params or {})}
    ros = []
    for k, v in pp.items():
        ros += ["-p", f"{k}:={v}"]
    proc = spawn("torsion_plant", "plant", ros_args=ros)
    d = Driver(ros_context, command_for)
    ok = d.spin_until(lambda: len(d.states) >= n, timeout)
    d.close()
    assert ok, f"got {len(d.states)} of {n} states; plant log:\n{spawn.log(proc)}"
    return d.states[:n], proc


def test_torque_step_rings_at_w_r_and_decays_at_modal_rate(spawn, ros_context):
    """Step torque: actuator velocity = rigid-body ramp + ripple at w_r decaying at -Re(pole)."""
    T, n, tau = 1e-3, 2500, 0.01
    states, _ = run_plant(spawn, ros_context, lambda s: (0, tau, s.sample_index), n, {"control_period_s": T})
    idx = np.array([s.sample_index for s in states])
    assert np.array_equal(idx, np.arange(n)), "lockstep: every sample once, in order"
    t = idx * T
    v = np.array([s.velocity[0] for s in states])
    model = lambda t, a, b, A, sig, w, ph: a * t + b + A * np.exp(-sig * t) * np.sin(w * t + ph)  # noqa: E731
    Ja, Jl = 0.0023, 0.0033
    p0 = [tau / (Ja + Jl), 0.0, np.ptp(v[:50]) / 2, 1.0, 200.0, 0.0]
    popt, _ = scipy.optimize.curve_fit(model, t, v, p0=p0, maxfev=20000)
    a, _, _, sig, w, _ = popt
    w_r, sigma = 201.444, 1.8445           # docs/model.md: w_r and -Re of the resonant pole pair
    assert abs(abs(w) - w_r) / w_r < 0.01, w
    assert abs(sig - sigma) / sigma < 0.05, sig
    assert abs(a - tau / (Ja + Jl)) / (tau / (Ja + Jl)) < 0.01  # rigid-body acceleration T/(J_a+J_L)


def test_joint_states_mirror_the_state_every_tenth_sample(spawn, ros_context):
    proc = spawn("torsion_plant", "plant", ros_args=["-p", "joint_states_every:=10"])
    d = Driver(ros_context, lambda s: (0, 0.01, s.sample_index))
    assert d.spin_until(lambda: len(d.joint_states) >= 20, 30), spawn.log(proc)
    d.close()
    by_stamp = {(s.header.stamp.sec, s.header.stamp.nanosec): s for s in d.states}
    for js in d.joint_states[:20]:
        s = by_stamp[(js.header.stamp.sec, js.header.stamp.nanosec)]
        assert s.sample_index % 10 == 0
        assert list(js.name) == ["actuator", "load"]
        assert list(js.position) == list(s.position) and list(js.velocity) == list(s.velocity)
        assert js.effort[0] == s.torque and js.effort[1] == 0.0   # effort: drive torque on the actuator


def test_lockstep_runs_are_identical(spawn, ros_context):
    rng_cmd = lambda s: (0, 0.01 * math.sin(0.37 * s.sample_index) - 0.5 * s.position[0] - 0.01 * s.velocity[0],  # noqa: E731
                         s.sample_index)
    runs = []
    for _ in range(2):
        states, proc = run_plant(spawn, ros_context, rng_cmd, 800)
        spawn.stop(proc)
        runs.append(np.array([[*s.position, *s.velocity, *s.acceleration, s.torque] for s in states]))
    assert np.array_equal(runs[0], runs[1]), "two lockstep runs must be bit-identical"
    assert np.max(np.abs(runs[0][:, 0])) > 1e-4  # and the run did move


def test_bad_commands_are_rejected_saturated_and_counted(spawn, ros_context):
    plan = {5: (0, math.nan), 6: (0, math.inf), 7: (0, 5.0), 8: (1, 0.1)}   # 8: wrong mode

    def cmd(s):
        k = s.sample_index
        if k == 9:
            return (0, 0.0, k + 3)       # future index: rejected, plant waits for the right one
        mode, value = plan.get(k, (0, 0.01))
        return (mode, value, k)

    proc = spawn("torsion_plant", "plant", ros_args=["-p", "command_limit:=1.0", "-p", "command_timeout_s:=0.5"])
    d = Driver(ros_context, cmd)
    assert d.spin_until(lambda: any(s.sample_index == 8 for s in d.states), 30), spawn.log(proc)
    # sample 8 got a wrong-mode command: the plant stays at 8 and, after the timeout, says so
    d.spin_until(lambda: "paused at sample" in spawn.log(proc), 5.0)
    log = spawn.log(proc)
    by_k = {}
    for s in d.states:
        by_k.setdefault(s.sample_index, s)
    d.close()
    assert max(by_k) == 8, sorted(by_k)[-3:]
    assert by_k[6].rejected_commands == 1 and by_k[7].rejected_commands == 2   # NaN at 5, inf at 6
    assert by_k[8].saturated_commands == 1 and by_k[8].torque == 1.0          # 5.0 clipped to the limit
    assert by_k[6].torque == 0.0 and by_k[7].torque == 0.0                    # safe state applied for NaN/inf
    assert "non-finite command nan" in log and "saturated to 1" in log
    assert "plant input is torque" in log
    assert "paused at sample 8" in log


def test_a_lockstep_run_writes_its_figures_as_data(spawn, ros_context, tmp_path):
    """At duration_s the plant writes its run's figures to stats_file (what the benchmarks read, never
    its log text): 500 samples of 1 ms, t = 0.5 s, the one NaN command counted as rejected (the other 499 accepted), the
    steps per second its own samples over its wall time; and exits 0."""
    import json
    stats = tmp_path / "plant.json"
    proc = spawn("torsion_plant", "plant", ros_args=["-p", "duration_s:=0.5", "-p", f"stats_file:={stats}"])
    d = Driver(ros_context, lambda s: (0, math.nan if s.sample_index == 5 else 0.01, s.sample_index))
    assert d.spin_until(lambda: proc.poll() is not None, 60), spawn.log(proc)
    d.close()
    assert proc.returncode == 0, spawn.log(proc)
    f = json.loads(stats.read_text())
    c = f["commands"]      # the gate's counters
    assert (f["samples"], c["rejected"], c["saturated"], c["accepted"]) == (500, 1, 0, 499), f
    assert abs(f["t_s"] - 0.5) < 1e-12 and abs(f["steps_per_s"] * f["wall_s"] - 500) < 1e-6, f
    assert "ticks" not in f         # lockstep: no tick figures


def test_unknown_parameter_is_a_clear_error(spawn):
    proc = spawn("torsion_plant", "plant", ros_args=["-p", "integration_stepp_s:=1e-4"])
    assert proc.wait(30) == 2
    assert "unknown parameter(s) ['integration_stepp_s']" in spawn.log(proc)


def test_bad_parameter_set_is_a_clear_error(spawn):
    proc = spawn("torsion_plant", "plant", ros_args=["-p", "params:=no_such_set"])
    assert proc.wait(30) == 2
    assert "no parameter set named 'no_such_set'" in spawn.log(proc)


def test_realtime_holds_last_command_then_goes_safe(spawn, ros_context):
    """Free-running: wall-clock ticks with the last command held; silence -> zero torque once
    command_timeout_s has passed, logged.

    Timed on the plant's own clock: each State's DDS source timestamp (when the plant wrote it), not
    when this process took it. A loaded host delays what a Python receiver takes by up to ~0.9 s and
    drops part of it (6 busy loops, load ~12: 19-104 States/s received, sample_index advancing at
    245-454/s over the receiver's 2 s, while the plant's stamps said 386-430 ticks/s): the receiver's
    count failed this test at '199 states/s' twice under load.
    """
    T, timeout_s = 0.002, 0.5
    proc = spawn("torsion_plant", "plant", ros_args=["-p", "mode:=realtime", "-p", f"control_period_s:={T}",
                                                     "-p", f"command_timeout_s:={timeout_s}"])
    d = Driver(ros_context, lambda s: (0, 0.02, s.sample_index))
    assert d.spin_until(lambda: len(d.states) >= 200, 30), spawn.log(proc)
    i0 = len(d.states)
    d.spin_until(lambda: False, 2.0)
    k = np.array([s.sample_index for s in d.states[i0:]])
    t = np.array(d.written_s[i0:])
    # paced by the wall clock: consecutive ticks T apart (median: a late tick is skipped, not bursted,
    # and moves only its own two intervals), ticking without command requests, and on average not
    # faster than 1/T (a lockstep-fast plant would be many times faster)
    step = np.diff(t)[np.diff(k) == 1]
    assert step.size > 50 and abs(np.median(step) - T) < 0.1 * T, f"median tick interval {np.median(step) * 1e3:.3f} ms"
    rate = (k[-1] - k[0]) / (t[-1] - t[0])
    print(f"[realtime] {rate:.0f} ticks/s, median interval {np.median(step) * 1e3:.3f} ms, {k.size} States taken")
    assert 300 < rate < 560, f"{rate:.0f} plant ticks/s at a 500 Hz plant ({t[-1] - t[0]:.2f} s of its clock)"
    assert all(s.dt_s == T for s in d.states)
    assert d.states[-1].torque == pytest.approx(0.02)       # held
    d.answer = False
    t_stop = time.time()
    assert d.spin_until(lambda: any(s.torque == 0.0 and w > t_stop for s, w in zip(d.states, d.written_s)), 30), \
        "the plant never went to zero torque"
    d.close()
    w_zero = next(w for s, w in zip(d.states, d.written_s) if s.torque == 0.0 and w > t_stop)
    # the plant heard the last command no earlier than it was sent: zero no sooner than the timeout after it
    quiet = w_zero - d.answered_s
    print(f"[realtime] zero torque {quiet:.3f} s after the last command (timeout {timeout_s} s)")
    assert timeout_s <= quiet < timeout_s + 0.5, f"zero torque {quiet:.3f} s after the last command"
    assert all(s.torque == pytest.approx(0.02) for s, w in zip(d.states, d.written_s) if t_stop < w < d.answered_s + timeout_s)
    assert "holding 0 (safe state)" in spawn.log(proc)
