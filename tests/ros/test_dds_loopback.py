"""Discovery limited to this machine keeps every DDS socket on the loopback interface.

A node's UDP sockets are read from the kernel (/proc/<pid>/fd socket inodes matched in
/proc/net/udp and udp6, what `ss -lunp` shows): with the bench's Fast DDS profile
(scripts/fastdds_localhost.xml, selected by scripts/_activate.sh and tests/conftest.py) every one is
bound to 127.0.0.1; with rmw_fastrtps' own LOCALHOST setting alone some are bound to 0.0.0.0 or to
the machine's network address (the reason for the profile). The scripts select the profile from a
user's plain shell, and honour the user's ROS_DOMAIN_ID: the test process, on that domain, sees the
script's nodes, and their discovery ports are that domain's (RTPS: 7400 + 250 * domain + ...).
"""
from __future__ import annotations

import os
import socket
import struct
import subprocess
from pathlib import Path

import pytest

from torsion.bench._proc import stop_group
from torsion_testing import ROOT, executable, wait_for

pytestmark = pytest.mark.ros

PROFILE = ROOT / "scripts" / "fastdds_localhost.xml"
DDS_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE", "ROS_AUTOMATIC_DISCOVERY_RANGE")


def udp_sockets(pid: int) -> list[tuple[str, int]]:
    """(local address, local port) of every UDP socket process ``pid`` holds."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:  # closed meanwhile
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:["):-1])
    out = []
    for table, family in (("/proc/net/udp", socket.AF_INET), ("/proc/net/udp6", socket.AF_INET6)):
        if not Path(table).exists():
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[9] not in inodes:
                continue
            addr_hex, port_hex = f[1].split(":")
            raw = bytes.fromhex(addr_hex)
            # the kernel prints each 32-bit word in host (little-endian) order
            words = b"".join(struct.pack("<I", struct.unpack(">I", raw[i:i + 4])[0]) for i in range(0, len(raw), 4))
            out.append((socket.inet_ntop(family, words), int(port_hex, 16)))
    return out


def domain_of(port: int) -> int:
    """The ROS domain an RTPS well-known port belongs to (port base 7400, domain gain 250)."""
    return (port - 7400) // 250


def _plant(tmp: Path, env: dict[str, str], tag: str) -> tuple[subprocess.Popen, Path]:
    """An idle lockstep plant in its own namespace, started once it has said it is up."""
    log = tmp / f"{tag}.log"
    p = subprocess.Popen([str(executable("torsion_plant", "plant")), "--ros-args", "-r", f"__ns:=/{tag}"],
                         stdout=open(log, "w"), stderr=subprocess.STDOUT, start_new_session=True, env=env)
    assert wait_for(lambda: "plant lofaro2008" in log.read_text() or p.poll() is not None, 60.0), log.read_text()
    assert p.poll() is None, log.read_text()
    return p, log


def test_profile_binds_loopback_only_and_nodes_still_discover(tmp_path, ros_context, ros_domain_id):
    p, log = _plant(tmp_path, dict(os.environ), "lo_plant")
    try:
        import rclpy
        node = rclpy.create_node("loopback_probe", context=ros_context)
        try:
            # discovery works over the profile (the test process uses it too): the plant's topics appear
            seen = wait_for(lambda: "/lo_plant/state" in dict(node.get_topic_names_and_types()), 30.0)
            assert seen, "the plant's /lo_plant/state was not discovered over the loopback profile"
        finally:
            node.destroy_node()
        socks = udp_sockets(p.pid)
        assert len(socks) >= 2, socks  # its discovery and user-data unicast sockets at least
        assert all(addr == "127.0.0.1" for addr, _ in socks), f"sockets not on loopback: {socks}"
        assert any(domain_of(port) == ros_domain_id for _, port in socks), (ros_domain_id, socks)
    finally:
        assert stop_group(p, 10.0) == 0, log.read_text()


def test_rmw_localhost_alone_binds_every_interface(tmp_path):
    """What the profile is for: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST alone (no profile) leaves
    sockets on 0.0.0.0 / the network address (rmw_fastrtps Jazzy adds an all-interface UDPv4)."""
    env = {k: v for k, v in os.environ.items() if k not in DDS_VARS}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    p, log = _plant(tmp_path, env, "rmw_plant")
    try:
        socks = udp_sockets(p.pid)
        assert any(addr != "127.0.0.1" for addr, _ in socks), socks
    finally:
        assert stop_group(p, 10.0) == 0, log.read_text()


@pytest.mark.parametrize("user, expect", [
    ({}, (str(PROFILE), "SYSTEM_DEFAULT")),                                   # the scripts' default: LOCALHOST
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, (str(PROFILE), "SYSTEM_DEFAULT")),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, ("", "SUBNET")),           # the user's choice stands
    ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/x/mine.xml"}, ("/x/mine.xml", "LOCALHOST")),  # so does their profile
])
def test_activate_selects_the_profile_for_localhost(user, expect):
    env = {k: v for k, v in os.environ.items() if k not in DDS_VARS} | user
    r = subprocess.run(["bash", "-c", '. scripts/_activate.sh; printf "%s|%s" "${FASTRTPS_DEFAULT_PROFILES_FILE:-}"'
                        ' "$ROS_AUTOMATIC_DISCOVERY_RANGE"'], cwd=ROOT, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert tuple(r.stdout.split("|")) == expect


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (by /proc/<n>/stat parent ids)."""
    parent: dict[int, int] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            parent[int(d)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, todo = [], [pid]
    while todo:
        q = todo.pop()
        kids = [c for c, pp in parent.items() if pp == q]
        out += kids
        todo += kids
    return out


def test_script_honours_the_users_domain_and_binds_loopback(tmp_path, ros_context, ros_domain_id):
    """closed_loop.sh from a user's plain shell (ROS_DOMAIN_ID set, no DDS settings): its nodes are
    on the user's domain (this process, on it, sees them) and every node socket is on 127.0.0.1."""
    env = {k: v for k, v in os.environ.items() if k not in DDS_VARS} | {
        "ROS_DOMAIN_ID": str(ros_domain_id), "LOG_DIR": str(tmp_path / "logs")}
    script = subprocess.Popen(["bash", str(ROOT / "scripts" / "closed_loop.sh"), "p", "--mode", "realtime",
                               "--duration", "6"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              env=env, start_new_session=True)
    try:
        import rclpy
        node = rclpy.create_node("domain_probe", context=ros_context)
        try:
            seen = wait_for(lambda: "/state" in dict(node.get_topic_names_and_types()) or script.poll() is not None,
                            60.0, interval=0.1)
            assert seen and script.poll() is None, "the script's /state was not seen on the user's ROS_DOMAIN_ID"
        finally:
            node.destroy_node()
        socks: dict[int, list[tuple[str, int]]] = {}
        for pid in _children(script.pid):
            try:
                if "python" in Path(f"/proc/{pid}/cmdline").read_text(errors="replace"):
                    socks[pid] = udp_sockets(pid)
            except OSError:  # ended meanwhile
                continue
        nodes = {pid: s for pid, s in socks.items() if s}
        assert nodes, f"no node process with UDP sockets among the script's children: {socks}"
        for pid, s in nodes.items():
            assert all(addr == "127.0.0.1" for addr, _ in s), (pid, s)
            assert any(domain_of(port) == ros_domain_id for _, port in s), (pid, s)
        out, _ = script.communicate(timeout=120)
    finally:
        if script.poll() is None:
            stop_group(script, 10.0)
    assert script.returncode == 0, out
    assert f"ROS_DOMAIN_ID {ros_domain_id}" in out, out


@pytest.mark.parametrize("user", [{"ROS_DOMAIN_ID": "77"}, {}])
def test_bench_takes_the_users_domain_or_claims_one(tmp_path, user):
    """bench.sh (no runs: it sets up, says its domains and ends) keeps a ROS_DOMAIN_ID the user set
    (its runs then go one after another on it); unset, each run claims one of 101..200 (torsion
    sweep: tests/ros/test_sweep_cli.py checks the domains of parallel runs)."""
    env = {k: v for k, v in os.environ.items() if k not in (*DDS_VARS, "ROS_DOMAIN_ID")} | user
    r = subprocess.run(["bash", str(ROOT / "scripts" / "bench.sh"), "--runs", "", "--out", str(tmp_path)],
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    line = next(ln for ln in r.stdout.splitlines() if "ROS_DOMAIN_ID=" in ln)
    if user:
        assert "ROS_DOMAIN_ID=77 (yours), the runs one after another" in line, line
    else:
        assert "ROS_DOMAIN_ID=one claimed per run (101..200)" in line, line
