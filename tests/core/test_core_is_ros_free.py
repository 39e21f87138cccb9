"""The core (everything under src/torsion) must not import ROS, not even inside a function.

tests/core/test_model.py imports every module with rclpy blocked; this reads every file's import
statements, so an import that only runs when a function is called (a lazy import) is caught too.
``ament_index_python`` (a package-path lookup, used by bench/_proc to find node executables for
the benchmarks) is not a ROS runtime import and is allowed."""
import ast
from pathlib import Path

import torsion

ROS_MODULES = {"rclpy", "rcl_interfaces", "rosidl_runtime_py", "rosbag2_py", "launch", "launch_ros",
               "torsion_msgs", "sensor_msgs", "diagnostic_msgs", "std_msgs", "builtin_interfaces",
               "torsion_plant", "torsion_control", "torsion_rig_driver", "torsion_ros"}
CORE = Path(torsion.__file__).parent


def test_no_ros_imports_anywhere_in_the_core():
    files = sorted(CORE.rglob("*.py"))
    assert len(files) >= 100 and CORE / "rig" / "driver" / "core.py" in files
    for f in files:
        for node in ast.walk(ast.parse(f.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            for n in names:
                assert n.split(".")[0] not in ROS_MODULES, f"{f.relative_to(CORE.parent)} imports {n}"
