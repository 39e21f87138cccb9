"""torsion sweep through the real nodes (issue 18): a design file as a node's params file and as a
run's controller, its measured loop against the prediction and the loop without the remedy, a
folder that holds a run refused, parallel runs equal to sequential ones on domains of their own;
and runs that do not collide: a second plant on a domain refuses to start, a realtime plant that
misses periods says so while it runs."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
import yaml

from torsion_testing import wait_for

pytestmark = pytest.mark.filterwarnings("ignore")


def torsion(*args: str, timeout: float = 600, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "import sys; from torsion.cli import main; sys.exit(main())",
                           *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


@pytest.fixture(scope="module")
def notch_file(tmp_path_factory):
    """torsion design notch's PD + notch for lofaro2008 at 1 ms, as a user writes it."""
    f = tmp_path_factory.mktemp("design") / "notch_my.yaml"
    r = torsion("design", "notch", "--params", "lofaro2008", "--pd", "--out", str(f))
    assert r.returncode == 0, r.stderr
    return f


def test_a_design_file_is_a_nodes_params_file_as_written(spawn, notch_file):
    """Issue 18: the design file's /** section reached the plant ([FATAL] parameter 'mode' must be
    lockstep or realtime, got 'torque'). Its section is the notch controller's: the container of
    notch_controller and plant takes it as it is and runs."""
    p = spawn("torsion_ros", "container", "notch_controller", "plant", "--until", "plant",
              ros_args=["--params-file", str(notch_file), "-p", "plant:duration_s:=0.05",
                        "-p", "plant:wait_for_subscribers:=1", "-p", "plant:joint_states_every:=0"])
    assert p.wait(120) == 0, spawn.log(p)
    log = spawn.log(p)
    assert "FATAL" not in log and "duration reached: 50 samples" in log, log


def test_sweep_of_a_design_against_its_prediction_and_without_the_remedy(tmp_path, notch_file):
    """`torsion sweep --params ... --controller notch_my.yaml`: the nodes composed, the bag, the Bode
    files and report.md; the measured loop is the predicted one (what torsion closed-loop and bode
    --law predict: r with r' and r'') within 0.1 dB, and the PD alone (the loop without the notch)
    is in bode.json and the report. Run again into the same folder: refused in one line, the first
    run's result untouched."""
    out = tmp_path / "my"
    r = torsion("sweep", "--params", "lofaro2008", "--controller", str(notch_file), "--frequencies-rad-s",
                "64.55,209.6", "--out", str(out))
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    for f in ("metadata.yaml", "bode.png", "bode.svg", "bode.csv", "bode.json", "report.md", "analyzer.json",
              "params.yaml", "controller.yaml", "container.log", "run.json"):
        assert (out / f).is_file(), f
    doc = json.loads((out / "bode.json").read_text())
    pts = doc["points"]
    assert len(pts) == 2 and doc["injection"] == "reference"
    for p in pts:
        assert abs(p["gain_error_db"]) < 0.1, p
    # at the band's edge the old prediction (r alone) said -15.5 dB; the nodes measure -8.1
    assert pts[0]["gain_db"] == pytest.approx(-8.10, abs=0.1)
    assert doc["model"]["without_remedy"].startswith("PD alone")
    report = (out / "report.md").read_text()
    assert "Without the remedy (PD alone" in report and "## Run" in report
    sec = yaml.safe_load((out / "params.yaml").read_text())
    assert sec["plant"]["ros__parameters"]["mode"] == "lockstep"
    assert sec["notch_controller"]["ros__parameters"]["reference_lockstep"] is True
    before = (out / "analyzer.json").stat().st_mtime_ns
    again = torsion("sweep", "--params", "lofaro2008", "--controller", str(notch_file), "--frequencies-rad-s",
                    "64.55", "--out", str(out), timeout=120)
    assert again.returncode == 2, again.stdout + again.stderr
    line = again.stderr.strip()
    assert "\n" not in line and "holds a run" in line and str(out) in line, line
    assert (out / "analyzer.json").stat().st_mtime_ns == before


def _open_loop_run(tmp_path, name: str, w: str) -> str:
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump({"title": name, "plant": {"params": "lofaro2008", "period_s": 1e-3},
                                 "sweep": {"frequencies_rad_s": w, "amplitude": 0.05, "settle_s": 0.3,
                                           "refine": False}}))
    return str(f)


def test_parallel_runs_are_the_sequential_runs_on_domains_of_their_own(tmp_path):
    """Two run files: in parallel (--jobs 2) each on a ROS domain of its own claimed from 101..200, and
    each run's points exactly those of the same runs one after another."""
    files = [_open_loop_run(tmp_path, "a", "40,150"), _open_loop_run(tmp_path, "b", "80,300")]
    par = torsion("sweep", *files, "--out", str(tmp_path / "par"), "--jobs", "2")
    assert par.returncode == 0, par.stdout[-3000:] + par.stderr[-2000:]
    seq = torsion("sweep", *files, "--out", str(tmp_path / "seq"), "--jobs", "1")
    assert seq.returncode == 0, seq.stdout[-3000:] + seq.stderr[-2000:]
    domains = set()
    for name in ("a", "b"):
        p = json.loads((tmp_path / "par" / name / "bode.json").read_text())["points"]
        s = json.loads((tmp_path / "seq" / name / "bode.json").read_text())["points"]
        assert [(x["w_rad_s"], x["gain_db"], x["phase_deg"]) for x in p] == \
               [(x["w_rad_s"], x["gain_db"], x["phase_deg"]) for x in s]
        domains.add(json.loads((tmp_path / "par" / name / "run.json").read_text())["ros_domain_id"])
    assert len(domains) == 2 and all(101 <= d <= 200 for d in domains), domains
    assert "[a] " in par.stdout and "[b] " in par.stdout


def test_a_second_plant_on_a_domain_refuses_to_start(spawn):
    """Issue 18: two sweeps on one ROS_DOMAIN_ID died after ~11 s with ~350 ERROR lines, nothing saying
    a second plant was there. The second plant refuses in one line, exit 2; the first runs on."""
    first = spawn("torsion_plant", "plant", ros_args=["-p", "mode:=realtime", "-p", "wait_for_subscribers:=0",
                                                      "-p", "duration_s:=60.0", "-p", "joint_states_every:=0"])
    assert wait_for(lambda: "realtime clock started" in spawn.log(first), 60, interval=0.2), spawn.log(first)
    second = spawn("torsion_plant", "plant", ros_args=["-p", "mode:=lockstep", "-p", "wait_for_subscribers:=0"])
    assert second.wait(60) == 2, spawn.log(second)
    log = spawn.log(second)
    fatal = [ln for ln in log.splitlines() if "FATAL" in ln]
    assert len(fatal) == 1 and "another node already publishes /state" in fatal[0], log
    assert first.poll() is None, spawn.log(first)


def test_a_rig_driver_on_a_domain_with_a_plant_refuses_before_opening_its_ports(spawn, tmp_path):
    """Issue 18 item 6, the rig side: a driver started on a domain where a plant already publishes
    State refuses in one line (exit 2) naming that plant, and the plant runs on. Its ports do not
    exist here: it refuses before it opens them when discovery shows the plant within its first
    second, and otherwise stops within its first 10 s (both were seen: discovery of the plant's
    publisher took over a second in 3 of 5 runs), never running on beside the plant."""
    first = spawn("torsion_plant", "plant", ros_args=["-p", "mode:=realtime", "-p", "wait_for_subscribers:=0",
                                                      "-p", "duration_s:=60.0", "-p", "joint_states_every:=0"])
    assert wait_for(lambda: "realtime clock started" in spawn.log(first), 60, interval=0.2), spawn.log(first)
    ports = {k: str(tmp_path / f"no-{k}") for k in ("motor_port", "load_port", "drive_port")}
    driver = spawn("torsion_rig_driver", "driver", ros_args=[x for k, v in ports.items() for x in ("-p", f"{k}:={v}")])
    assert driver.wait(60) == 2, spawn.log(driver)
    log = spawn.log(driver)
    fatal = [ln for ln in log.splitlines() if "FATAL" in ln]
    assert len(fatal) == 1 and "another node already publishes /state" in fatal[0] and "/plant" in fatal[0], log
    assert "Traceback" not in log, log
    assert first.poll() is None, spawn.log(first)


def test_a_realtime_plant_that_misses_periods_says_so_while_it_runs(spawn):
    """Issue 18: a realtime run with 5,239 missed periods of 7,999 said so only in an INFO line at the
    end. At 20 kHz this host misses most periods: a warning comes while the run goes, before its end."""
    p = spawn("torsion_plant", "plant", ros_args=["-p", "mode:=realtime", "-p", "wait_for_subscribers:=0",
                                                  "-p", "control_period_s:=5e-5", "-p", "duration_s:=1.0",
                                                  "-p", "joint_states_every:=0", "-p", "publish_clock:=false"])
    t0 = time.monotonic()
    assert p.wait(120) == 0, spawn.log(p)
    log = spawn.log(p).splitlines()
    warn = next(i for i, ln in enumerate(log) if "[WARN]" in ln and "missed" in ln and "more than 1 %" in ln)
    end = next(i for i, ln in enumerate(log) if "duration reached" in ln)
    assert warn < end, "\n".join(log)
    assert time.monotonic() - t0 < 120
