"""End to end over DDS and pseudo-terminals: emulator process <-serial-> driver node <-DDS-> this test.

Bauds are raised (encoders 38400, drive 115200) where the baud is not the
point, to keep the suite short; the loop is capped at period_s = 4 ms.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.serial]   # a real serial link timed against the wall clock

rclpy = pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from torsion import params as params_mod  # noqa: E402
from torsion.model import ChainModel  # noqa: E402
from torsion.rig.emulator import EmulatorProcess  # noqa: E402
from torsion_testing import wait_for  # noqa: E402

ENC_BAUD, DRIVE_BAUD = 38400, 115200




def driver_args(info, **extra) -> list[str]:
    p = {"motor_port": info["motor_encoder"], "load_port": info["load_encoder"], "drive_port": info["drive"],
         "encoder_baud": ENC_BAUD, "drive_baud": DRIVE_BAUD, "period_s": 0.004, "diagnostics_period_s": 0.2,
         "rt_priority": 5, **extra}  # the serial threads at a real-time priority, as on a control PC
    out = []
    for k, v in p.items():
        out += ["-p", f"{k}:={v}"]
    return out


class Client:
    """Answers each State with ``policy(msg) -> duty or None``; records states and diagnostics."""

    def __init__(self, ctx, policy):
        from diagnostic_msgs.msg import DiagnosticArray

        from torsion_msgs.msg import Command, State
        from torsion_ros import COMMAND_TOPIC, CONTROL_QOS, STATE_TOPIC

        self.node = rclpy.create_node("rig_test_client", context=ctx)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.Command = Command
        self.pub = self.node.create_publisher(Command, COMMAND_TOPIC, CONTROL_QOS)
        self.states: list = []
        self.diags: list = []
        self.policy = policy
        self.node.create_subscription(State, STATE_TOPIC, self.on_state, CONTROL_QOS)
        self.node.create_subscription(DiagnosticArray, "diagnostics", self.diags.append, 10)
        self.offset_ns = time.time_ns() - time.monotonic_ns()

    def mono_s(self, msg) -> float:
        return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec - self.offset_ns) * 1e-9

    def on_state(self, msg):
        self.states.append((self.mono_s(msg), msg))
        duty = self.policy(msg)
        if duty is not None:
            self.send(msg.sample_index, duty)

    def send(self, index, duty, mode=None):
        c = self.Command(state_index=int(index), mode=self.Command.MODE_DUTY if mode is None else mode,
                         value=float(duty))
        self.pub.publish(c)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()


def applied_duty(trace, t0_monotonic_s):
    """(times on this machine's monotonic clock, duty) of every duty change the drive applied."""
    rows = [(r["t_s"] + t0_monotonic_s, r["duty"]) for r in trace if r.get("port") == "drive" and r.get("duty") is not None]
    return np.array(rows)


def lock_in(t, y, w):
    """Phasor of y at w: least squares y = p cos + q sin + c0 + c1 t -> p - j q."""
    A = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t), t - t.mean()])
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    return c[0] - 1j * c[1]


def simulate_position(model, changes, t_end, t_query, h=5e-5):
    """Actuator angle of ``model`` driven by the duty the drive applied (exact ZOH on an h grid,
    scipy's lsim, independent of the emulator's own stepping), at the times ``t_query``."""
    import scipy.signal

    t0 = changes[0, 0] - 0.01
    grid = np.arange(t0, t_end, h)
    idx = np.searchsorted(changes[:, 0], grid, side="right") - 1
    u = np.where(idx >= 0, changes[np.clip(idx, 0, None), 1], 0.0)
    sys_ = scipy.signal.StateSpace(model.A, model.B, model.C[0:1], model.D[0:1])
    _, y, _ = scipy.signal.lsim(sys_, u, grid - t0, interp=False)
    return np.interp(t_query, grid, y)


def start_rig(spawn, tmp_path, *emu_args, **drv):
    emu = EmulatorProcess("--encoder-baud", str(ENC_BAUD), "--drive-baud", str(DRIVE_BAUD), *emu_args,
                          folder=tmp_path / "emu").__enter__()
    proc = spawn("torsion_rig_driver", "driver", ros_args=driver_args(emu.info, **drv))
    return emu, proc


@pytest.mark.parametrize("pole_rad_s", [0.0, 70.0], ids=["no_pole", "pole70"])
def test_open_loop_duty_sweep_recovers_the_emulator_model(spawn, ros_context, tmp_path, pole_rad_s):
    # watchdog relaxed: on a loaded 2-core CI machine this process may stall for >0.1 s
    emu, proc = start_rig(spawn, tmp_path, "--drive-pole-rad-s", str(pole_rad_s), command_timeout_s=1.0)
    amp, points = 0.05, [20.0, 70.0]
    ramp_s, settle_s, periods = 0.4, 1.2, {20.0: 6, 70.0: 20}
    plan = {"w": None, "t0": None}

    def policy(msg):
        if plan["w"] is None:
            return 0.0
        t = client.mono_s(msg) - plan["t0"]
        env = 0.5 - 0.5 * math.cos(math.pi * min(t / ramp_s, 1.0))   # raised-cosine start: rings the coupler less
        return amp * env * math.sin(plan["w"] * t)

    client = Client(ros_context, policy)
    try:
        # states flowing is not enough: the driver must also hear our commands (and enable the drive)
        assert wait_for(lambda: len(client.states) > 20 and client.pub.get_subscription_count() > 0, 30,
                        spin=lambda: client.spin(0.05)), spawn.log(proc)
        client.spin(0.5)
        windows = {}
        for w in points:
            plan["w"], plan["t0"] = w, time.monotonic()
            T = 2 * math.pi / w
            client.spin(settle_s + periods[w] * T + 0.05)
            windows[w] = (plan["t0"] + settle_s, plan["t0"] + settle_s + periods[w] * T)
        plan["w"] = None
        client.spin(0.1)
    finally:
        client.close()
        emu.__exit__(None, None, None)
    trace = emu.trace()
    changes = applied_duty(trace, emu.info["t0_monotonic_s"])
    base = params_mod.load("lofaro2008")
    models = {p: ChainModel(base.with_motor(__import__("dataclasses").replace(base.motor, drive_pole_rad_s=p or None)),
                            input="duty") for p in (0.0, 70.0)}
    t_all = np.array([t for t, _ in client.states])
    th_all = np.array([m.position[0] for _, m in client.states])
    dt_all = np.array([m.dt_s for _, m in client.states][1:])
    T_s = float(np.median(dt_all))
    np.savez(tmp_path / "sweep.npz", t=t_all, th=th_all, changes=changes, windows=np.array(list(windows.values())))
    # period_s = 4 ms is a floor; dt_s is the measured sample time (longer when the machine is loaded)
    assert 0.0035 < T_s < 0.05, T_s
    # dt_s is the stamp difference between consecutive samples (a sample this test's own subscriber
    # missed under load spans two periods, so compare consecutive indices only)
    idx = np.array([m.sample_index for _, m in client.states])
    consecutive = np.diff(idx)[1:] == 1
    assert consecutive.mean() > 0.95, f"{(~consecutive).sum()} gaps in {consecutive.size} samples"
    assert np.all(np.abs(np.diff(t_all)[1:] - dt_all[1:])[consecutive] < 1e-3)
    # the comparison needs the drive enabled throughout (the watchdog is relaxed to 1 s)
    t0m = emu.info["t0_monotonic_s"]
    offs = [r["t_s"] + t0m for r in trace if r.get("cmd") == "DI"]
    assert not any(ta - 0.5 < t < tb for t in offs for ta, tb in windows.values()), "drive disabled mid-sweep"
    sims = {p: simulate_position(models[p], changes, t_all[-1] + 0.01, t_all) for p in models}
    for w, (ta, tb) in windows.items():
        sel = (t_all >= ta) & (t_all < tb)
        assert sel.sum() > 60, sel.sum()
        # The same lock-in on the measured angle and on the model driven by the duty the drive
        # actually applied (late or irregular commands on a loaded machine affect both alike):
        Y = lock_in(t_all[sel], th_all[sel], w)
        ratio = Y / lock_in(t_all[sel], sims[pole_rad_s][sel], w)
        other = Y / lock_in(t_all[sel], sims[70.0 if pole_rad_s == 0.0 else 0.0][sel], w)
        gain_err_db = 20 * math.log10(abs(ratio))
        phase_err_deg = math.degrees(np.angle(ratio))
        # Bound: gain 0.5 dB (position quantization 227 urad against >= 0.2 rad amplitude, duty
        # resolution 1/2047, the emulator's 0.1 ms plant step); phase: the host's latch-time
        # estimate (write time + 1 byte) may be off by up to ~2 ms on average on a loaded
        # machine, i.e. w * 2 ms, plus 2 deg.
        bound_deg = math.degrees(w * 0.002) + 2.0
        print(f"pole {pole_rad_s:g} rad/s, w {w:g} rad/s: gain error {gain_err_db:+.3f} dB, phase error "
              f"{phase_err_deg:+.2f} deg (bound {bound_deg:.1f}); vs the other model: "
              f"{20 * math.log10(abs(other)):+.2f} dB, {math.degrees(np.angle(other)):+.1f} deg; "
              f"T_s {T_s * 1e3:.2f} ms; |Y| {abs(Y):.3f} rad")
        assert abs(gain_err_db) < 0.5, (w, gain_err_db, phase_err_deg)
        assert abs(phase_err_deg) < bound_deg, (w, gain_err_db, phase_err_deg, bound_deg)
        # the other model (with / without the 70 rad/s pole) is clearly rejected by the same data
        sep_deg = abs(math.degrees(np.angle(other)))
        assert sep_deg > 3 * bound_deg or abs(20 * math.log10(abs(other))) > 1.5, (w, sep_deg)
    # and the analytic response of the right model is what the open-loop Bode of the rig shows:
    # |H| at 70 rad/s, model with the pole 3 dB and 45 deg below the one without (a finding to see)
    h0, h70 = (models[p].frequency_response(70.0, "position[0]")[0] for p in (0.0, 70.0))
    assert 20 * math.log10(abs(h70 / h0)) == pytest.approx(-3.01, abs=0.01)
    assert math.degrees(np.angle(h70 / h0)) == pytest.approx(-45.0, abs=0.01)


def test_watchdog_commands_stop_duty_zero_within_the_timeout(spawn, ros_context, tmp_path):
    emu, proc = start_rig(spawn, tmp_path, command_timeout_s=0.1)
    state = {"on": True}
    client = Client(ros_context, lambda m: (0.30 + 0.01 * (m.sample_index % 2)) if state["on"] else None)
    try:
        assert wait_for(lambda: len(client.states) > 100, 30, spin=lambda: client.spin(0.05)), spawn.log(proc)
        state["on"] = False
        client.spin(0.6)
        n_after = len(client.states)
        client.spin(0.3)
        assert len(client.states) > n_after + 30   # the driver keeps sampling while disarmed
    finally:
        client.close()
        emu.__exit__(None, None, None)
    tr = [r for r in emu.trace() if r.get("port") == "drive" and r.get("cmd") in ("W", "EN", "DI")]
    last_on = max(i for i, r in enumerate(tr) if r["cmd"] == "W" and r["arg"] not in (0, None))
    off = tr[last_on + 1:]
    assert [r["cmd"] for r in off[:2]] == ["W", "DI"] and off[0]["arg"] == 0, off[:3]
    gap_s = off[0]["t_s"] - tr[last_on]["t_s"]
    print(f"watchdog: W 0 {gap_s * 1e3:.1f} ms after the last commanded W (timeout 100 ms)")
    # the last W went out ~0.5 ms after its command; the watchdog trips 0.1 s after that command
    assert 0.09 < gap_s < 0.13, gap_s
    assert not any(r["cmd"] in ("W", "EN") and r.get("arg") not in (0,) for r in off[2:]), off[2:5]
    levels = [(s.name, s.level) for d in client.diags for s in d.status if s.name == "rig/loop"]
    assert (("rig/loop", b"\x01") in levels), levels[-5:]


def test_port_vanishes_fault_published_reconnect_no_stale_command(spawn, ros_context, tmp_path):
    emu, proc = start_rig(spawn, tmp_path, command_timeout_s=0.2)
    client = Client(ros_context, lambda m: 0.20 + 0.01 * (m.sample_index % 2))
    try:
        assert wait_for(lambda: len(client.states) > 100, 30, spin=lambda: client.spin(0.05)), spawn.log(proc)
        k_pre = client.states[-1][1].sample_index
        t_fault = time.monotonic()
        emu.fault(fault="vanish", port="motor_encoder", for_s=1.0)
        # a stale command (answering a pre-fault sample, duty 0.5) keeps coming for the whole test
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            client.send(k_pre, 0.5)
            client.spin(0.01)
        n_before = sum(1 for t, _ in client.states if t < t_fault + 1.0)
    finally:
        client.close()
        emu.__exit__(None, None, None)
    after = [m for t, m in client.states if t > t_fault + 1.0]
    assert len(after) > 100, "the loop must resume after the port comes back"
    assert after[0].sample_index > k_pre and all(b.sample_index == a.sample_index + 1 for a, b in zip(after, after[1:]))
    errors = [s for d in client.diags for s in d.status if s.level == b"\x02"]
    assert any(s.name == "rig/motor_encoder" for s in errors) and any("fault" in s.message for s in errors)
    tr = emu.trace()
    t_v = next(r["t_s"] for r in tr if r.get("fault") == "vanish")
    t_back = next(r["t_s"] for r in tr if r.get("event") == "reappeared")
    drive = [r for r in tr if r.get("port") == "drive" and r.get("cmd") in ("W", "EN", "DI")]
    post = [r for r in drive if r["t_s"] > t_v]
    i_di = next(i for i, r in enumerate(post) if r["cmd"] == "DI")
    # safe at once: W 0 then DI within 0.1 s of the port vanishing (a command that was still valid
    # before the driver saw the loss may precede them)
    assert post[i_di - 1]["cmd"] == "W" and post[i_di - 1]["arg"] == 0, post[:i_di + 1]
    assert post[i_di]["t_s"] - t_v < 0.1
    resumed = [r for r in post if r["t_s"] > t_back]
    assert any(r["cmd"] == "EN" for r in resumed), "fresh commands re-enable the drive"
    print(f"vanish: DI {1e3 * (post[i_di]['t_s'] - t_v):.1f} ms after the port vanished; back after "
          f"{t_back - t_v:.2f} s, EN {1e3 * (next(r for r in resumed if r['cmd'] == 'EN')['t_s'] - t_back):.0f} ms later")
    stale_word = 1024  # duty_to_word(0.5) = round(0.5 * 2047)
    assert not any(r["cmd"] == "W" and r["arg"] == stale_word for r in post[i_di:]), \
        "a command answering a pre-fault sample reached the drive after the fault"
    assert any(r["cmd"] == "W" and r["arg"] in (409, 430) for r in resumed)   # 0.20 / 0.21 fresh ones
    assert n_before > 0


def test_ports_that_do_not_exist_are_reported_on_the_console_and_diagnostics_say_no_data(spawn, ros_context,
                                                                                           tmp_path):
    """Started with serial ports that do not exist, the driver says why on its console (one line per
    port), and its diagnostics say ERROR, no data, never ok, while no sample flows."""
    ports = {k: str(tmp_path / f"no-such-{k}") for k in ("motor_port", "load_port", "drive_port")}
    proc = spawn("torsion_rig_driver", "driver",
                 ros_args=[a for k, v in {**ports, "diagnostics_period_s": 0.2}.items() for a in ("-p", f"{k}:={v}")])
    client = Client(ros_context, lambda m: None)
    loop = lambda: [s for d in client.diags for s in d.status if s.name == "rig/loop"]  # noqa: E731
    try:
        assert wait_for(lambda: len(loop()) >= 5 and all(f"cannot open {p}" in spawn.log(proc) for p in ports.values()),
                        30, spin=lambda: client.spin(0.05)), spawn.log(proc)
    finally:
        client.close()
    log = spawn.log(proc)
    for name, path in zip(("motor_encoder", "load_encoder", "drive"), ports.values()):
        lines = [ln for ln in log.splitlines() if f"cannot open {path}" in ln]
        assert len(lines) == 1 and "[ERROR]" in lines[0] and f"{name}: " in lines[0], lines  # once, not every retry
    assert not client.states and proc.poll() is None
    assert all(s.level == b"\x02" and s.message.startswith("no data: waiting for motor_encoder, load_encoder, drive")
               for s in loop()), [(s.level, s.message) for s in loop()]
    rate = [kv.value for kv in loop()[-1].values if kv.key == "rate_hz"]
    assert rate == ["0.0"]
    per_port = {s.name: s for d in client.diags[-1:] for s in d.status}
    assert all(per_port[f"rig/{n}"].level == b"\x02" and "cannot open" in per_port[f"rig/{n}"].message
               for n in ("motor_encoder", "load_encoder", "drive"))


@pytest.mark.parametrize("override,match", [
    ("nodee:=3", "unknown parameter"),
    ("node:=99", "'node' must be 1..63"),
    ("duty_limit:=1.5", "'duty_limit'"),
])
def test_bad_driver_parameters_are_refused_with_the_reason(spawn, tmp_path, override, match):
    proc = spawn("torsion_rig_driver", "driver", ros_args=["-p", override])
    assert proc.wait(60) == 2
    assert match in spawn.log(proc)


def test_emulator_executable_prints_its_ports(spawn, tmp_path):
    proc = spawn("torsion_rig_driver", "emulator", "--dir", str(tmp_path / "p"), "--duration-s", "1.0",
                 "--ports-json", str(tmp_path / "ports.json"))
    assert proc.wait(60) == 0
    log = spawn.log(proc)
    for name in ("motor_encoder", "load_encoder", "drive"):
        assert str(tmp_path / "p" / name) in log
    import json
    info = json.loads((tmp_path / "ports.json").read_text())
    assert info["baud"] == {"motor_encoder": 9600, "load_encoder": 9600, "drive": 38400}
    bad = spawn("torsion_rig_driver", "emulator", "--params", "whalley2000", "--dir", str(tmp_path / "q"))
    assert bad.wait(60) == 2 and "motor electrics" in spawn.log(bad)
