"""The rig core (protocols, emulator, driver threads) must not import ROS."""
import ast
from pathlib import Path

import torsion.rig

ROS_MODULES = {"rclpy", "rcl_interfaces", "torsion_msgs", "sensor_msgs", "diagnostic_msgs", "std_msgs",
               "builtin_interfaces", "torsion_plant", "torsion_control", "torsion_rig_driver", "torsion_ros"}


def test_no_ros_imports_under_src_torsion_rig_and_bench_rig():
    files = list(Path(torsion.rig.__file__).parent.rglob("*.py"))  # the driver and emulator packages too
    files.append(Path(torsion.rig.__file__).parents[1] / "bench" / "rig.py")
    assert len(files) >= 9
    for f in files:
        for node in ast.walk(ast.parse(f.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                assert n.split(".")[0] not in ROS_MODULES, f"{f.name} imports {n}"
