"""The live view (torsion_control foxglove) seen by a real WebSocket client speaking the Foxglove
protocol: its JSON control frames (serverInfo, advertise, subscribe) and binary message frames
(opcode 1, subscription id, log time, payload), during a lockstep open-loop sweep of the plant and
analyzer nodes over DDS (the client: torsion.bench._ws, shared with ``torsion bench live``). The
CDR payloads are decoded with a typestore built from the advertised ros2msg schemas alone
(torsion.bag.typestore_from_schemas), as a Foxglove client does."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from torsion_testing import ROOT, Spawner, ros_params, wait_for

pytestmark = pytest.mark.ros

pytest.importorskip("websockets.sync.client")
from torsion.bench._ws import SUBPROTOCOLS, FoxgloveClient  # noqa: E402  (client side of the framing)


def _port(log: str) -> int | None:
    m = re.search(r"serving ws://127\.0\.0\.1:(\d+)", log)
    return int(m.group(1)) if m else None


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """foxglove node (free port) + a WebSocket client subscribed to every topic it serves, then
    analyzer (plant_input, 3 points, 1 ms) and a lockstep lofaro2008 plant that starts once both
    the analyzer's and the live view's State readers are matched; run to the analyzer's end."""
    tmp = tmp_path_factory.mktemp("live")
    spawn = Spawner(tmp)
    client = None
    try:
        # the live view also serves /excitation here, so the analyzer can wait for its readers
        # (wait_subscribers: its excitation and command writers matched before it answers State 0):
        # what the view gets does not then depend on how fast DDS discovery is on a loaded machine
        from torsion_control.foxglove import TOPICS
        fox = spawn("torsion_control", "foxglove", ros_args=ros_params(
            port=0, control_period_s=0.001, topics=TOPICS + ",excitation:torsion_msgs/msg/Excitation"))
        assert wait_for(lambda: _port(spawn.log(fox)) or fox.poll() is not None, 60), spawn.log(fox)
        port = _port(spawn.log(fox))
        assert port, spawn.log(fox)
        client = FoxgloveClient(port)
        topics = ["/state", "/command", "/frequency_point", "/sweep_progress", "/bode", "/clock", "/excitation"]
        client.read_advertise(set(topics))
        client.subscribe(topics)
        res_file = tmp / "analyzer.json"
        an = spawn("torsion_control", "analyzer", ros_args=ros_params(
            injection="plant_input", input="torque", control_period_s=0.001, loop_w_rad_s=20.0,
            frequencies_rad_s="60.0,150.0,400.0", amplitude=0.05, settle_s=0.4, refine="false",
            result_file=str(res_file), wait_subscribers=1))
        plant = spawn("torsion_plant", "plant", ros_args=ros_params(params="lofaro2008", input="torque",
                                                              control_period_s=0.001, joint_states_every=0,
                                                              wait_for_subscribers=2))
        assert wait_for(lambda: an.poll() is not None, 300), spawn.log(an)[-3000:]
        assert an.returncode == 0, spawn.log(an)[-3000:]
        spawn.stop(plant)
        client.quiet_for(1.0)             # what is still on its way
        client.close()
        assert spawn.stop(fox) == 0, spawn.log(fox)[-2000:]
        yield {"client": client, "online": json.loads(res_file.read_text()), "fox_log": spawn.log(fox),
               "plant_log": spawn.log(plant)}
    finally:
        if client is not None:
            client.close()
        spawn.close()


def test_state_over_websocket_is_every_sample_of_the_sweep(sweep):
    """Every State of the run, decoded from the CDR frames: >= 1,000, sample_index 0, 1, 2, ...
    with none missing or repeated, and the plant's own state in them (th_a moves, dt_s the period)."""
    c = sweep["client"]
    assert c.subprotocol in SUBPROTOCOLS
    ch = c.channels["/state"]
    assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == ("cdr", "ros2msg", "torsion_msgs/msg/State")
    ts = c.typestore()
    msgs = [ts.deserialize_cdr(p, "torsion_msgs/msg/State") for _, p in c.messages["/state"]]
    k = np.array([m.sample_index for m in msgs], dtype=np.int64)
    # contiguous from the first sample; a repeat is the plant's re-send of a State nobody answered
    # yet (it logs "republishing it"; after the analyzer's end, or a stalled answer under load)
    assert k[0] == 0 and set(np.diff(k).tolist()) <= {0, 1}, k[np.flatnonzero(np.diff(k) - 1)]
    k = np.unique(k)
    assert k.size >= 1000, k.size
    if k.size < len(msgs):
        assert "republishing it" in sweep["plant_log"]
    assert all(m.dt_s == 0.001 and m.position.size == 2 for m in msgs)
    th_a = np.array([m.position[0] for m in msgs])
    assert np.ptp(th_a) > 1e-5, np.ptp(th_a)                    # the excitation drives the motor side
    log_times = np.array([t for t, _ in c.messages["/state"]])
    assert np.all(np.diff(log_times) >= 0)                       # receive times, in order
    assert re.search(r"live_messages=\d+", sweep["fox_log"])
    # the commands answering them came too (the analyzer's), every one from the first after its writer
    # matched the live view's reader (the plant waits for its State readers, not the command's)
    cmds = [ts.deserialize_cdr(p, "torsion_msgs/msg/Command") for _, p in c.messages["/command"]]
    ci = np.unique([m.state_index for m in cmds])
    # (how many the analyzer sent before its writer matched is DDS discovery's, load-dependent: 78-437
    # here); from then on every one, to the end of the run
    assert ci.size >= 1000 and ci[-1] >= k[-1] - 1 and np.array_equal(ci, np.arange(ci[0], ci[-1] + 1)), ci[:5]


def test_frequency_points_over_websocket_equal_the_analyzers_result(sweep):
    """The FrequencyPoint frames decode to exactly the analyzer's points (its result_file, the
    analyzer.json of a run: same floats, bit for bit: the CDR is passed through), and /bode's last
    JSON message holds the same points with the ZOH model's gain at each frequency."""
    from torsion.fr.compare import model_response
    from torsion.model import ChainModel
    from torsion.params import load

    c, online = sweep["client"], sweep["online"]
    ts = c.typestore()
    pts = [ts.deserialize_cdr(p, "torsion_msgs/msg/FrequencyPoint") for _, p in c.messages["/frequency_point"]]
    assert online["status"] == "complete" and len(online["points"]) == 3
    assert len(pts) == len(online["points"])
    for got, want in zip(pts, online["points"]):
        for key in ("point_index", "w_rad_s", "gain_db", "phase_deg", "amplitude", "periods", "settle_s",
                    "quality_db", "coherence"):
            assert getattr(got, key) == want[key], (key, getattr(got, key), want[key])
    bode = json.loads(c.messages["/bode"][-1][1])
    assert [p["w_rad_s"] for p in bode["points"]] == [p["w_rad_s"] for p in online["points"]]
    assert [p["gain_db"] for p in bode["points"]] == [p["gain_db"] for p in online["points"]]
    w = np.array([p["w_rad_s"] for p in online["points"]])
    zoh = 20 * np.log10(np.abs(model_response(ChainModel(load("lofaro2008")), w, dt_s=0.001)))
    np.testing.assert_allclose([p["model_gain_db"] for p in bode["points"]], zoh, atol=1e-9)
    # the measured points lie on the prediction (the node test's own tolerance: 0.1 dB)
    assert max(abs(p["gain_error_db"]) for p in bode["points"]) < 0.1
    assert max(abs(p["phase_error_deg"]) for p in bode["points"]) < 1.0
    curve = bode["prediction"]
    assert len(curve) >= 400
    assert curve[0]["w_rad_s"] == pytest.approx(20.0) and curve[-1]["w_rad_s"] == pytest.approx(1000.0)
    # the curve passes through the model at each point
    for p in bode["points"]:
        q = min(curve, key=lambda e: abs(e["w_rad_s"] - p["w_rad_s"]))
        assert q["w_rad_s"] == p["w_rad_s"] and abs(q["gain_db"] - p["model_gain_db"]) < 1e-9
        # modulo 360: three points this far apart leave the measured unwrapping its own branch
        assert abs((q["phase_deg"] - p["phase_deg"] + 180.0) % 360.0 - 180.0) < 1.0, (q, p)
    assert len(c.messages["/bode"]) == 3                         # one message per point, as measured
    prog = [ts.deserialize_cdr(p, "torsion_msgs/msg/SweepProgress") for _, p in c.messages["/sweep_progress"]]
    assert prog and prog[-1].phase == "done", [m.phase for m in prog[-3:]]


def test_layout_names_only_what_the_live_view_serves():
    """The shipped Foxglove layout: every message path's topic is served and its first field exists
    in that topic's message type (State, Command, Reference, SweepProgress) or in /bode's schema."""
    from torsion.bag import MessageTypes
    from torsion.live import BODE_SCHEMA, BODE_TOPIC
    from torsion_control.foxglove import TOPICS
    layout = json.loads((ROOT / "torsion_control" / "config" / "foxglove_layout.json").read_text())
    types = {"/" + t.split(":")[0].lstrip("/"): t.split(":")[1] for t in TOPICS.split(",")}
    mt = MessageTypes()
    paths = []
    for cfg in layout["configById"].values():
        for s in cfg.get("paths", []):
            paths += [s["value"]] + ([s["xValuePath"]] if "xValuePath" in s else [])
        if "xAxisPath" in cfg:
            paths.append(cfg["xAxisPath"]["value"])
        if "topicPath" in cfg:
            paths.append(cfg["topicPath"])
    assert len(paths) >= 10
    for path in paths:
        topic, _, rest = path.partition(".")
        field = re.split(r"[.\[]", rest)[0] if rest else ""
        if topic == BODE_TOPIC:
            assert field in BODE_SCHEMA["properties"], path
            continue
        assert topic in types, path
        if field:
            names = [n for n, _ in mt.typestore.fielddefs[mt.ensure(types[topic])][1]]
            assert field in names, (path, names)
    assert Path(ROOT / "install" / "torsion_control" / "share" / "torsion_control" / "config"
                / "foxglove_layout.json").is_file()


def test_port_in_use_is_a_one_line_error(spawn):
    """A second live view on the same port exits 2 with one [FATAL] line naming the address."""
    a = spawn("torsion_control", "foxglove", ros_args=ros_params(port=0, topics="state:torsion_msgs/msg/State"))
    assert wait_for(lambda: _port(spawn.log(a)) or a.poll() is not None, 60), spawn.log(a)
    port = _port(spawn.log(a))
    b = spawn("torsion_control", "foxglove", ros_args=ros_params(port=port, topics="state:torsion_msgs/msg/State"))
    assert wait_for(lambda: b.poll() is not None, 60)
    log = spawn.log(b)
    assert b.returncode == 2, log
    fatal = [ln for ln in log.splitlines() if "[FATAL]" in ln]
    assert len(fatal) == 1 and f"127.0.0.1:{port}" in fatal[0] and "Traceback" not in log, log


def test_torsion_live_serves_a_closed_loop_prediction_and_stops_cleanly(tmp_path):
    """``torsion live`` with a law: the node it runs serves /bode (the law's sampled closed loop
    builds), a client sees the channels, and SIGINT stops it with exit 0 and no traceback."""
    import os
    import shutil
    import signal
    import subprocess
    log = tmp_path / "live.log"
    with open(log, "w") as fh:
        p = subprocess.Popen([shutil.which("torsion") or "torsion", "live", "--port", "0", "--law", "smc",
                              "--injection", "reference", "--period", "1e-4"], stdout=fh, stderr=subprocess.STDOUT,
                             start_new_session=True)
    try:
        assert wait_for(lambda: _port(log.read_text()) or p.poll() is not None, 60), log.read_text()
        port = _port(log.read_text())
        assert port, log.read_text()
        client = FoxgloveClient(port)
        client.read_advertise({"/bode", "/state", "/frequency_point"})
        assert client.channels["/bode"]["encoding"] == "json"
        client.close()
        os.killpg(p.pid, signal.SIGINT)
        assert p.wait(30) == 0, log.read_text()
        assert "Traceback" not in log.read_text() and "live_messages=" in log.read_text()
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)


def test_in_the_container_beside_the_run(tmp_path):
    """``foxglove`` as a component of the torsion_ros container with the analyzer and a lockstep
    plant (intra-process DDS): a client that subscribes while the analyzer holds its first answer
    gets every State from its first one on, contiguous (a backlog as deep as the run: a composed
    lockstep run outpaces realtime, and a Python client in a loaded test host may not)."""
    import os
    import signal
    import subprocess

    import yaml

    from torsion.bench._proc import executable
    pf = tmp_path / "params.yaml"
    pf.write_text(yaml.safe_dump({
        "foxglove": {"ros__parameters": {"port": 0, "backlog": 100000}},
        "analyzer": {"ros__parameters": {"injection": "plant_input", "input": "torque", "control_period_s": 0.001,
                                         "frequencies_rad_s": "60.0,150.0,400.0", "amplitude": 0.05,
                                         "settle_s": 0.4, "refine": False, "start_delay_s": 4.0}},
        "plant": {"ros__parameters": {"params": "lofaro2008", "input": "torque", "control_period_s": 0.001,
                                      "joint_states_every": 0, "wait_for_subscribers": 1}}}))
    log = tmp_path / "container.log"
    with open(log, "w") as fh:
        p = subprocess.Popen([str(executable("torsion_ros", "container")), "foxglove", "analyzer", "plant",
                              "--until", "analyzer", "--ros-args", "--params-file", str(pf)],
                             stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
    client = None
    try:
        assert wait_for(lambda: _port(log.read_text()) or p.poll() is not None, 90), log.read_text()
        client = FoxgloveClient(_port(log.read_text()))
        client.read_advertise({"/state"})
        client.subscribe(["/state"])
        assert p.wait(300) == 0, log.read_text()[-3000:]
        client.quiet_for(1.0)
        ts = client.typestore()
        k = np.array([ts.deserialize_cdr(m, "torsion_msgs/msg/State").sample_index
                      for _, m in client.messages["/state"]], dtype=np.int64)
        assert k.size >= 1000 and set(np.diff(k).tolist()) <= {0, 1}, (k.size, k[:3])
    finally:
        if client is not None:
            client.close()
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
