"""Controller nodes end to end: plant, controller and reference publisher as separate
processes over DDS, in lockstep, compared sample by sample with the ROS-free core
(torsion.laws.simulate runs the same law on the same exact-ZOH plant)."""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from torsion_testing import ROOT

sys.path.insert(0, str(ROOT / "tests" / "core" / "laws"))
from _fit import dominant_modes  # noqa: E402

pytestmark = pytest.mark.ros


def config_file(law: str) -> Path:
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory("torsion_control")) / "config" / f"{law}.yaml"


class Recorder:
    """Test-side node: records controller_status and the commands. With ``relay`` it sits on the
    command path: the controller publishes on ``command_ctl`` (remapped), the recorder re-publishes
    each command on ``command`` at once; it opens that publisher only when everything else is
    matched, so the plant (which starts when a command publisher appears) starts last and no
    command can be missed (a missed one would stall the lockstep plant)."""

    def __init__(self, ctx, states: bool = False, relay: bool = False):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from torsion_msgs.msg import Command, ControllerStatus, State
        from torsion_ros import LATCHED_QOS
        # a deep reader history: the test spins slower than the lockstep loop runs
        CONTROL_QOS = QoSProfile(depth=100_000, reliability=ReliabilityPolicy.RELIABLE)
        self.node = rclpy.create_node("test_recorder", context=ctx)
        self.states, self.commands, self.status = {}, {}, []
        if states:  # off by default: a Python subscriber on a 1-2 kHz stream can fall behind on a loaded machine
            self.node.create_subscription(State, "state", lambda m: self.states.setdefault(m.sample_index, m),
                                          CONTROL_QOS)
        self.Command, self.relay_pub = Command, None
        self.node.create_subscription(Command, "command_ctl" if relay else "command", self.on_command, CONTROL_QOS)
        self.node.create_subscription(ControllerStatus, "controller_status", self.status.append, LATCHED_QOS)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)

    def spin_until(self, pred, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end and not pred():
            self.ex.spin_once(timeout_sec=0.02)
        return pred()

    def on_command(self, m):
        if self.relay_pub is not None:
            self.relay_pub.publish(m)
        self.commands.setdefault(m.state_index, m)

    def open_gate(self):
        from torsion_ros import CONTROL_QOS
        self.relay_pub = self.node.create_publisher(self.Command, "command", CONTROL_QOS)

    def drain(self, complete, quiet_s=0.5, timeout=10.0):
        """Spin until complete() or no new message for quiet_s."""
        end, last, last_t = time.monotonic() + timeout, -1, time.monotonic()
        while time.monotonic() < end and not complete():
            self.ex.spin_once(timeout_sec=0.02)
            total = len(self.states) + len(self.commands)
            if total != last:
                last, last_t = total, time.monotonic()
            elif time.monotonic() - last_t > quiet_s:
                break

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()


def _ros_args(params: dict) -> list[str]:
    out = []
    for k, v in params.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, float):
            v = repr(v)
        out += ["-p", f"{k}:={v}"]
    return out


def run_loop(spawn, ctx, law, n, dt, controller=None, plant=None, reference=None, timeout=90.0):
    """Run n lockstep samples (plant, reference publisher, controller: three processes; the test
    relays the commands, see Recorder); returns (recorder, {name: proc})."""
    rec = Recorder(ctx, relay=True)
    procs = {
        "plant": spawn("torsion_plant", "plant", ros_args=_ros_args(
            {"mode": "lockstep", "control_period_s": dt, "duration_s": n * dt, "command_timeout_s": 2.0,
             **(plant or {})})),
        "reference": spawn("torsion_control", "reference", ros_args=_ros_args({"lockstep": True, **(reference or {})})),
        "controller": spawn("torsion_control", f"{law}_controller",
                            ros_args=["--params-file", str(config_file(law)), "-r", "command:=command_ctl"]
                            + _ros_args({"reference_lockstep": True, **(controller or {})})),
    }
    t0 = time.monotonic()
    up = lambda: (rec.node.count_publishers("state") >= 1 and rec.node.count_subscribers("state") >= 2  # noqa: E731
                  and rec.node.count_publishers("command_ctl") >= 1 and rec.node.count_publishers("reference") >= 1
                  and rec.node.count_subscribers("reference") >= 1 and rec.node.count_subscribers("command") >= 1)
    assert rec.spin_until(up, 30.0), "nodes did not come up:\n" + "\n".join(spawn.log(p) for p in procs.values())
    rec.spin_until(lambda: False, 1.0)
    rec.open_gate()
    t1 = time.monotonic()
    done = rec.spin_until(lambda: procs["plant"].poll() is not None, timeout)
    t2 = time.monotonic()
    rec.drain(lambda: len(rec.commands) >= n)
    print(f"[timing] up {t1 - t0:.1f} s, run {t2 - t1:.1f} s, drain {time.monotonic() - t2:.1f} s, "
          f"commands {len(rec.commands)}")
    rec.close()
    assert done and procs["plant"].returncode == 0, "plant did not finish:\n" + spawn.log(procs["plant"]) \
        + "\ncontroller:\n" + spawn.log(procs["controller"])
    return rec, procs


def _commands(rec, n):
    """Commands by sample: the recorder relays them, so every one answering samples 0..n-1 is there.
    Identical commands on the same exact-ZOH plant mean an identical state trajectory, so the commands
    are what is compared."""
    assert sorted(rec.commands)[:n] == list(range(n))
    return np.array([rec.commands[k].value for k in range(n)])


def _predict(law_name, n, dt, controller, plant_params, plant_input, traj):
    from torsion import params as params_mod
    from torsion.laws import build_law, read_node_yaml
    from torsion.laws.simulate import simulate
    from torsion.model import ChainModel
    cfg = {**read_node_yaml(config_file(law_name)), **(controller or {})}
    law = build_law(cfg, law_name)
    return simulate(ChainModel(params_mod.load(plant_params), plant_input), law, dt, n, traj.at), law


def _check_matches_core(rec, n, pred, rtol=1e-6):
    cmd = _commands(rec, n)
    np.testing.assert_allclose(cmd, pred["command"], atol=rtol * np.max(np.abs(pred["command"])))
    return cmd


def test_p_voltage_kp10_poles_match_sampled_loop(spawn, ros_context):
    """Eq. 36 loop, K_p = 10 at 1 ms: the decay and frequency of the lockstep run are the sampled-loop pole's."""
    from torsion import params as params_mod
    from torsion.laws import build_law
    from torsion.laws.closed_loop import sampled_loop
    from torsion.laws.trajectory import Trajectory
    from torsion.model import ChainModel
    n, dt = 1500, 1e-3
    ctl = {"kp": 10.0, "kd": 0.0, "mode": "voltage"}     # plain P (p.yaml ships PD)
    rec, _ = run_loop(spawn, ros_context, "p", n, dt, ctl, {"input": "voltage"}, {"kind": "step", "amplitude": 0.01})
    pred, _ = _predict("p", n, dt, ctl, "lofaro2008", "voltage", Trajectory("step", 0.01))
    cmd = _check_matches_core(rec, n, pred)
    got = max(dominant_modes(cmd[300:], dt), key=lambda z: z.real)   # u = kp (r - th_a): th_a's modes
    poles = sampled_loop(ChainModel(params_mod.load("lofaro2008"), "voltage"),
                         build_law({"law": "p", **ctl}), dt).poles_s
    want = poles[np.argmax(poles.real)]
    print(f"\n  K_p = 10: lockstep {got.real:.4f} +- {abs(got.imag):.3f}j, sampled loop {want.real:.4f} +- "
          f"{abs(want.imag):.3f}j 1/s (continuous Eq. 36 loop: -3.909 +- 109.8j)")
    assert got.real == pytest.approx(want.real, rel=0.02)
    assert abs(got.imag) == pytest.approx(abs(want.imag), rel=0.02)


def test_p_voltage_kp50_diverges_and_node_faults_safely(spawn, ros_context):
    """K_p = 50 is unstable (docs/laws.md: +85.7 1/s continuous; +110.6 sampled at 1 ms): from a 1e-5 rad step the
    run grows at the sampled-loop rate, the node detects |position| > 10 rad, faults and commands exactly
    0 from then on."""
    from torsion import params as params_mod
    from torsion.laws import build_law
    from torsion.laws.closed_loop import sampled_loop
    from torsion.model import ChainModel
    n, dt, r = 400, 1e-3, 1e-5
    ctl = {"kp": 50.0, "kd": 0.0, "mode": "voltage", "divergence_position_rad": 10.0}
    rec, _ = run_loop(spawn, ros_context, "p", n, dt, ctl, {"input": "voltage"}, {"kind": "step", "amplitude": r})
    cmd = _commands(rec, n)
    zero = np.flatnonzero(cmd == 0.0)
    assert zero.size, "the K_p = 50 loop should diverge past 10 rad and fault within 0.4 s"
    k_fault = int(zero[0])
    th = r - cmd[k_fault - 1] / 50.0                     # th_a at the last live sample, from u = kp (r - th_a)
    assert 1.0 < abs(th) <= 10.0                         # it grew 5 decades and the fault came at the bound
    assert np.all(cmd[k_fault:] == 0.0) and np.all(cmd[:k_fault] != 0.0)
    last = rec.status[-1]
    assert last.state == last.STATE_FAULT and "divergence" in last.reason, last.reason
    poles = sampled_loop(ChainModel(params_mod.load("lofaro2008"), "voltage"),
                         build_law({"law": "p", **ctl}), dt).poles_s
    want = poles[np.argmax(poles.real)]
    got = max(dominant_modes(cmd[60:k_fault], dt), key=lambda z: z.real)
    print(f"\n  K_p = 50: fault at sample {k_fault}; growth {got.real:.2f} 1/s at {abs(got.imag):.1f} rad/s, "
          f"sampled loop {want.real:.2f} +- {abs(want.imag):.1f}j; reason: {last.reason}")
    assert got.real == pytest.approx(want.real, rel=0.02)
    assert abs(got.imag) == pytest.approx(abs(want.imag), rel=0.02)


@pytest.mark.parametrize("law", ["notch", "lowpass"])
def test_filtered_p_matches_core(spawn, ros_context, law):
    from torsion.laws.trajectory import Trajectory
    n, dt = 1000, 1e-3
    rec, _ = run_loop(spawn, ros_context, law, n, dt, {}, {}, {"kind": "sine", "amplitude": 0.01, "w_rad_s": 20.0})
    pred, _ = _predict(law, n, dt, {}, "lofaro2008", "torque", Trajectory("sine", 0.01, 20.0))
    _check_matches_core(rec, n, pred)


def test_re_rate_loop_matches_core(spawn, ros_context):
    """RE needs a 2 us period with the thesis gains (its 7.9 krad/s mode); 3000 samples = 6 ms."""
    from torsion.laws.trajectory import Trajectory
    n, dt = 3000, 2e-6
    rec, _ = run_loop(spawn, ros_context, "re", n, dt, {}, {"input": "voltage"}, {"kind": "step", "amplitude": 0.01})
    pred, _ = _predict("re", n, dt, {}, "lofaro2008", "voltage", Trajectory("step", 0.01))
    _check_matches_core(rec, n, pred)
    # rate loop: th_a' -> input_gain * v_in / (K_e + velocity_gain) = 200 * 0.01 / 20.04 rad/s (ringing at 7.9 krad/s)
    assert np.mean(pred["velocity"][-1000:, 0]) == pytest.approx(200 * 0.01 / (20 + 0.042685), rel=0.05)


def test_smc_tracks_sine_at_10_khz(spawn, ros_context):
    from torsion.laws.trajectory import Trajectory
    n, dt = 3000, 1e-4
    traj = Trajectory("sine", 0.01, 20.0)
    rec, _ = run_loop(spawn, ros_context, "smc", n, dt, {}, {}, {"kind": "sine", "amplitude": 0.01, "w_rad_s": 20.0})
    pred, law = _predict("smc", n, dt, {}, "lofaro2008", "torque", traj)
    _check_matches_core(rec, n, pred)
    err = pred["position"][1000:, 0] - pred["reference"][1000:]     # the run's trajectory (same commands)
    bound = law.phi / law.sampled(dt).lambda_d
    assert np.max(np.abs(err)) <= bound


def test_modal_whalley_step(spawn, ros_context):
    """whalley2000 with the designed H = (2, 1): unit step, both inertias settle at 1/3 (Eq. 7.21 DC gains)."""
    from torsion.laws.trajectory import Trajectory
    n, dt = 1500, 0.01
    rec, _ = run_loop(spawn, ros_context, "modal", n, dt, {}, {"params": "whalley2000"},
                      {"kind": "step", "amplitude": 1.0})
    pred, _ = _predict("modal", n, dt, {}, "whalley2000", "torque", Trajectory("step", 1.0))
    cmd = _check_matches_core(rec, n, pred)
    np.testing.assert_allclose(pred["position"][-1], [1 / 3, 1 / 3], rtol=5e-3)
    assert abs(cmd[-1]) < 1e-2 * np.max(np.abs(cmd[n // 10:]))      # settled: T -> k_bar (1 - H th) -> 0


def test_non_finite_state_and_reference_give_zero_command(spawn, ros_context):
    """The test plays the plant: a NaN state and a NaN reference are answered with exactly 0, and FAULT."""
    from torsion_msgs.msg import Reference, State
    from torsion_ros import CONTROL_QOS
    for bad in ("state", "reference"):
        proc = spawn("torsion_control", "p_controller", ros_args=["--params-file", str(config_file("p"))])
        rec = Recorder(ros_context)
        spub = rec.node.create_publisher(State, "state", CONTROL_QOS)
        rpub = rec.node.create_publisher(Reference, "reference", CONTROL_QOS)
        assert rec.spin_until(lambda: spub.get_subscription_count() >= 1 and rpub.get_subscription_count() >= 1, 30.0)
        # Publish the reference a few times: the writer can see the reader matched before the reader has
        # matched the writer, and a volatile sample sent in that gap is lost (seen under load).
        for _ in range(10):
            rpub.publish(Reference(position=0.1))
            rec.spin_until(lambda: False, 0.05)

        def state(k, x):
            return State(sample_index=k, dt_s=1e-3, units="oz-in", position=[x, 0.0], velocity=[0.0, 0.0],
                         acceleration=[0.0, 0.0], motor_current=math.nan, motor_voltage=math.nan)
        spub.publish(state(0, 0.0))
        assert rec.spin_until(lambda: 0 in rec.commands, 10.0)
        assert rec.commands[0].value == pytest.approx(0.3 * 0.1)
        if bad == "state":
            spub.publish(state(1, math.nan))
        else:
            rpub.publish(Reference(position=math.nan))
            rec.spin_until(lambda: False, 0.3)
            spub.publish(state(1, 0.0))
        spub.publish(state(2, 0.0))
        assert rec.spin_until(lambda: 2 in rec.commands and any(s.state == s.STATE_FAULT for s in rec.status), 10.0)
        assert rec.commands[1].value == 0.0 and rec.commands[2].value == 0.0
        fault = [s for s in rec.status if s.state == s.STATE_FAULT][0]
        assert ("non-finite measurement" if bad == "state" else "non-finite reference") in fault.reason
        rec.close()
        spawn.stop(proc)
        assert "FAULT" in spawn.log(proc)


def test_unknown_parameter_is_rejected(spawn):
    proc = spawn("torsion_control", "notch_controller",
                 ros_args=["--params-file", str(config_file("notch")), "-p", "notch_widht:=0.05"])
    assert proc.wait(30) == 2
    assert "notch_widht" in spawn.log(proc)


@pytest.mark.parametrize("separate", [False, True], ids=["composed", "separate"])
def test_script_realtime(tmp_path, separate):
    """scripts/closed_loop.sh: plant free-running at 1 kHz (wall clock), P + notch, sine reference, 1 s;
    one container process (default) or each node its own (--separate); it says what the loop did. The
    realtime plant starts its clock once its State readers (recorder, controller) have matched, so a
    separately started recorder has the whole run (before, on a quiet machine: "no State recorded")."""
    r = subprocess.run(["bash", str(ROOT / "scripts" / "closed_loop.sh"), "notch", "--mode", "realtime", "--ref", "sine",
                        "--duration", "1", *(["--separate"] if separate else [])], capture_output=True, text=True,
                       timeout=180, env={**os.environ, "LOG_DIR": str(tmp_path)})
    assert r.returncode == 0, r.stdout + r.stderr
    assert "duration reached: 1000 samples" in r.stdout
    result = [ln for ln in r.stdout.splitlines() if ln.startswith("result: ")]
    assert len(result) == 1 and "faults: none" in result[0] and "settled error" in result[0], r.stdout
    logs = (tmp_path / "controller.log") if separate else (tmp_path / "container.log")
    assert "FAULT" not in logs.read_text() and "Traceback" not in logs.read_text()


def test_script_help_and_usage():
    """closed_loop.sh --help prints the whole usage and exits 0; no argument prints it and exits 2."""
    h = subprocess.run(["bash", str(ROOT / "scripts" / "closed_loop.sh"), "--help"], capture_output=True, text=True)
    assert h.returncode == 0 and "LAW" in h.stdout and "ROS_DOMAIN_ID" in h.stdout and "set -e" not in h.stdout
    n = subprocess.run(["bash", str(ROOT / "scripts" / "closed_loop.sh")], capture_output=True, text=True)
    assert n.returncode == 2 and n.stdout == h.stdout
    b = subprocess.run(["bash", str(ROOT / "scripts" / "closed_loop.sh"), "nope"], capture_output=True, text=True)
    assert b.returncode == 2 and "unknown law 'nope'" in b.stderr


def test_enable_switch_at_run_time(spawn, ros_context):
    """enabled: false -> zero commands and DISABLED; true again -> the law runs; other parameters are read-only."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from torsion_msgs.msg import Reference, State
    from torsion_ros import CONTROL_QOS
    proc = spawn("torsion_control", "p_controller", ros_args=["--params-file", str(config_file("p"))])
    rec = Recorder(ros_context)
    spub = rec.node.create_publisher(State, "state", CONTROL_QOS)
    rpub = rec.node.create_publisher(Reference, "reference", CONTROL_QOS)
    client = AsyncParameterClient(rec.node, "p_controller")
    assert rec.spin_until(lambda: spub.get_subscription_count() >= 1 and rpub.get_subscription_count() >= 1
                          and client.services_are_ready(), 30.0), spawn.log(proc)
    for _ in range(10):            # across the DDS match gap (see test_non_finite_state_and_reference_give_zero_command)
        rpub.publish(Reference(position=0.1))
        rec.spin_until(lambda: False, 0.05)

    def answer(k):
        spub.publish(State(sample_index=k, dt_s=1e-3, units="oz-in", position=[0.0, 0.0], velocity=[0.0, 0.0],
                           acceleration=[0.0, 0.0], motor_current=math.nan, motor_voltage=math.nan))
        assert rec.spin_until(lambda: k in rec.commands, 10.0)
        return rec.commands[k].value

    def set_params(*params):
        fut = client.set_parameters(list(params))
        assert rec.spin_until(fut.done, 10.0)
        return fut.result().results

    assert answer(0) == pytest.approx(0.03)
    assert set_params(Parameter("enabled", value=False))[0].successful
    assert answer(1) == 0.0
    assert rec.spin_until(lambda: rec.status and rec.status[-1].state == rec.status[-1].STATE_DISABLED, 5.0)
    assert set_params(Parameter("enabled", value=True))[0].successful
    assert answer(2) == pytest.approx(0.03)
    res = set_params(Parameter("kp", value=5.0))[0]
    assert not res.successful and "read-only" in res.reason
    assert answer(3) == pytest.approx(0.03)
    rec.close()
