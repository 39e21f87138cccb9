"""A component that raises in a callback, composed with others in one container: the container prints
the traceback once and one [FATAL] line naming that node and the exception class, commands zero (the
controller's and the analyzer's last Command in the bag is 0, the plant holds zero, the rig driver leaves
the emulated drive at W 0 and disabled), stops the other
nodes, closes the bag (readable without repair) and exits 1 (torsion_ros.runner.EXIT_CALLBACK_RAISED).

The fault is injected by wrapping the component's callback in the container process (a launcher that
patches the class, then runs the container's main): no test hook in the nodes themselves."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
import yaml

pytestmark = pytest.mark.ros

TOPICS = "state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command"
# component -> (module, class, method, the nodes of the run)
CASES = {
    "plant": ("torsion_plant.plant", "PlantNode", "on_command", ["recorder", "trivial_controller", "plant"]),
    "trivial_controller": ("torsion_plant.trivial_controller", "TrivialController", "on_state",
                           ["recorder", "trivial_controller", "plant"]),
    "recorder": ("torsion_control.recorder", "RecorderNode", "_writer_for", ["recorder", "trivial_controller", "plant"]),
    "analyzer": ("torsion_control.analyzer", "Analyzer", "on_state", ["recorder", "analyzer", "plant"]),
    # a law's controller node (every law runs in the same ControllerNode)
    "p_controller": ("torsion_control.controller_node", "ControllerNode", "on_state", ["recorder", "p_controller", "plant"]),
    # the rig driver, on the emulator's serial ports: the drive is left disabled at zero duty
    "rig_driver": ("torsion_rig_driver.driver", "RigDriverNode", "on_command",
                   ["recorder", "trivial_controller", "driver"]),
}


def _launcher(module: str, cls: str, method: str, after: int) -> str:
    wrap_closure = method == "_writer_for"   # the recorder's callback is the closure it returns: its bag write fails
    return textwrap.dedent(f"""
        import sys, importlib
        mod = importlib.import_module({module!r})
        C = getattr(mod, {cls!r})
        orig = getattr(C, {method!r})
        calls = [0]
        def boom():
            calls[0] += 1
            if calls[0] == {after}:
                raise RuntimeError("injected fault after {after} calls")
        if {wrap_closure!r}:
            def patched(self, *a, **k):
                record = self.rec.record
                def failing(*a2, **k2):
                    boom()
                    return record(*a2, **k2)
                self.rec.record = failing
                return orig(self, *a, **k)
        else:
            def patched(self, *a, **k):
                boom()
                return orig(self, *a, **k)
        setattr(C, {method!r}, patched)
        from torsion_ros.container import main
        sys.exit(main(sys.argv[1:]))
    """)


@pytest.mark.parametrize("component", sorted(CASES))
def test_a_component_raising_in_a_callback_stops_the_run_safely(component, tmp_path, ros_domain_id):
    module, cls, method, nodes = CASES[component]
    emu = None
    if component == "rig_driver":
        from torsion.rig.emulator import EmulatorProcess
        emu = EmulatorProcess("--encoder-baud", "38400", "--drive-baud", "115200", folder=tmp_path / "emu").__enter__()
    sec = {"recorder": {"bag": str(tmp_path / "bag"), "topics": TOPICS},
           "trivial_controller": ({"kp": 1.0, "kd": 0.01, "offset": 0.05} if emu is None
                                  else {"kp": 0.0, "kd": 0.0, "offset": 0.2, "mode": 2}),    # duty 0.2 on the rig
           "p_controller": {"law": "p", "params": "lofaro2008", "kp": 0.3, "kd": 0.05, "mode": "torque",
                            "reference_lockstep": False},
           "rig_driver": {} if emu is None else {
               "motor_port": emu.info["motor_encoder"], "load_port": emu.info["load_encoder"],
               "drive_port": emu.info["drive"], "encoder_baud": 38400, "drive_baud": 115200, "period_s": 0.004,
               "command_timeout_s": 1.0},
           "analyzer": {"injection": "plant_input", "input": "torque", "control_period_s": 1e-3,
                        "frequencies_rad_s": "50.0,100.0", "amplitude": 0.05, "refine": False, "loop_w_rad_s": 20.0,
                        "wait_subscribers": 0, "start_delay_s": 0.2},
           "plant": {"params": "lofaro2008", "mode": "lockstep", "control_period_s": 1e-3, "duration_s": 30.0,
                     "wait_for_subscribers": 2, "joint_states_every": 0}}
    pf = tmp_path / "run.yaml"
    names = {"driver": "rig_driver"}     # container component -> its node's name (the params section)
    pf.write_text(yaml.safe_dump({names.get(k, k): {"ros__parameters": sec[names.get(k, k)]} for k in nodes}))
    after = 500
    try:
        p = subprocess.run([sys.executable, "-c", _launcher(module, cls, method, after), *nodes, "--ros-args",
                            "--params-file", str(pf)], capture_output=True, text=True, timeout=240)
    finally:
        if emu is not None:
            emu.__exit__(None, None, None)
    log = p.stdout + p.stderr
    assert p.returncode == 1, log[-3000:]
    assert log.count("Traceback (most recent call last)") == 1, log[-3000:]
    fatal = [ln for ln in log.splitlines() if "[FATAL]" in ln]
    assert len(fatal) == 1 and fatal[0].startswith(f"[FATAL] {component}: RuntimeError in a callback: injected"), \
        fatal or log[-3000:]
    assert all(names.get(n, n) in fatal[0] for n in nodes if names.get(n, n) != component), fatal[0]
    from torsion.bag import field_arrays, info
    assert (tmp_path / "bag" / "metadata.yaml").is_file(), log[-2000:]
    assert info(tmp_path / "bag")["message_count"] >= 0                     # closed: opens without repair
    if component in ("trivial_controller", "analyzer", "p_controller"):
        cmd = field_arrays(tmp_path / "bag", "/command", ["value"])["value"]
        assert cmd.size and cmd[-1] == 0.0, cmd[-5:]                        # the last command is zero
    if emu is not None:
        # the drive had the commanded duty, and was left at W 0 and disabled (what the drive executed)
        drive = [r for r in emu.trace() if r.get("port") == "drive" and r.get("cmd") in ("W", "EN", "DI")]
        assert any(r["cmd"] == "W" and r["arg"] == 409 for r in drive), drive[-5:]      # duty 0.2 was applied
        last_on = max(i for i, r in enumerate(drive) if r["cmd"] in ("EN",) or (r["cmd"] == "W" and r["arg"]))
        off = [r["cmd"] + ("" if r["arg"] is None else f" {r['arg']}") for r in drive[last_on + 1:]]
        assert off[:2] == ["W 0", "DI"] and "EN" not in off, off
