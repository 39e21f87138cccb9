"""Integers are accepted where a node's parameter is a float (ROS users write 1 for 1.0), both
as `-p name:=1` and in a params file (`kp: 1`); a value of the wrong kind is a one-line error."""
from __future__ import annotations

import re

import pytest

from torsion_testing import wait_for

pytestmark = pytest.mark.ros


def test_plant_takes_an_integer_period_and_reports_it_as_float(spawn):
    # period 1 s, 3 s simulated: lockstep with the trivial controller, done in 3 steps
    ctl = spawn("torsion_plant", "trivial_controller", ros_args=["-p", "kp:=1", "-p", "kd:=0"])
    plant = spawn("torsion_plant", "plant", ros_args=["-p", "control_period_s:=1", "-p", "duration_s:=3",
                                                      "-p", "command_timeout_s:=30"])
    assert plant.wait(120) == 0, spawn.log(plant)
    log = spawn.log(plant)
    assert "T = 1 s" in log and "Traceback" not in log
    m = re.search(r"duration reached: (\d+) samples, t = ([0-9.]+) s", log)
    assert m and int(m.group(1)) == 3 and float(m.group(2)) == pytest.approx(3.0, abs=1e-12), log
    assert spawn.stop(ctl) == 0


def test_controller_params_file_with_integer_gains(spawn, tmp_path):
    cfg = tmp_path / "p_int.yaml"
    cfg.write_text("p_controller:\n  ros__parameters:\n    law: p\n    kp: 1\n    kd: 0\n    command_limit: 2\n")
    ctl = spawn("torsion_control", "p_controller", ros_args=["--params-file", str(cfg)])
    assert wait_for(lambda: "p law" in spawn.log(ctl) or ctl.poll() is not None, 60, interval=0.2)
    assert ctl.poll() is None, spawn.log(ctl)
    assert spawn.stop(ctl) == 0
    assert "Traceback" not in spawn.log(ctl)


@pytest.mark.parametrize("pkg,exe,arg,name", [
    ("torsion_plant", "plant", "control_period_s:=fast", "control_period_s"),
    ("torsion_control", "analyzer", "refine:=3", "refine"),
])
def test_wrong_kind_is_one_line(spawn, pkg, exe, arg, name):
    proc = spawn(pkg, exe, ros_args=["-p", arg])
    assert proc.wait(60) == 2
    log = spawn.log(proc)
    fatal = [ln for ln in log.splitlines() if "[FATAL]" in ln]
    assert len(fatal) == 1 and f"'{name}'" in fatal[0], log
    assert "Traceback" not in log and "InvalidParameterTypeException" not in log
