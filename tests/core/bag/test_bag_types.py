"""Type hashes and definitions: the RIHS01 hash rosidl installed equals rosbags' computation for every
torsion_msgs type and the standard types the bench uses; definitions are the full .msg texts."""
from __future__ import annotations

from pathlib import Path

import pytest
from bagmsgs import types  # noqa: F401 (fixture)

from torsion.bag.errors import BagTypeError
from torsion.bag.msgdefs import DELIMITER, header_stamp_ns

MSG_DIR = Path(__file__).resolve().parents[3] / "torsion_msgs" / "msg"
TORSION = sorted(f"torsion_msgs/msg/{p.stem}" for p in MSG_DIR.glob("*.msg"))
STANDARD = ["sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock", "std_msgs/msg/Float64",
            "rcl_interfaces/msg/Log", "builtin_interfaces/msg/Time"]


@pytest.mark.parametrize("msgtype", TORSION + STANDARD)
def test_rihs01_installed_equals_computed(types, msgtype):
    installed = types.installed_rihs01(msgtype)
    assert installed is not None, f"no installed {msgtype} .json type description (workspace not built?)"
    assert installed.startswith("RIHS01_") and len(installed) == 7 + 64
    assert types.typestore.hash_rihs01(types.ensure(msgtype)) == installed
    assert types.rihs01(msgtype) == installed


@pytest.mark.parametrize("msgtype", TORSION)
def test_definition_is_msg_file_plus_each_dependency_once(types, msgtype):
    text = types.definition(msgtype)
    own = (MSG_DIR / f"{msgtype.split('/')[-1]}.msg").read_text().rstrip("\n")
    assert text.startswith(own)
    sections = text.split(DELIMITER + "\n")
    names = [s.split("\n", 1)[0] for s in sections[1:]]
    assert len(names) == len(set(names))
    # a message with a Header depends on exactly Header and Time
    if "std_msgs/Header header" in own:
        assert set(names) == {"MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"}


def test_unknown_type_is_a_clear_error(types):
    with pytest.raises(BagTypeError, match="no definition for message type 'nosuch_msgs/msg/Thing'"):
        types.ensure("nosuch_msgs/msg/Thing")
    with pytest.raises(BagTypeError, match="not of the form pkg/msg/Type"):
        types.ensure("Thing")


def test_header_detection_and_stamp(types):
    from bagmsgs import state_cdr
    assert types.has_header("torsion_msgs/msg/State")
    assert types.has_header("sensor_msgs/msg/JointState")
    assert not types.has_header("rosgraph_msgs/msg/Clock")
    assert not types.has_header("std_msgs/msg/Float64")
    assert header_stamp_ns(state_cdr(types, 1234567)) == 1234567 * 1_000_000
