"""Campaign runs on dask.distributed: Parquet rows as members finish, failing members as rows,
reproducible member for member whatever the number of workers; kill -9 and --resume; a real
scheduler and two worker processes started by the dask CLIs."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from _helpers import SMALL, results, same

from torsion import campaign
from torsion.campaign import store as campaign_store
from torsion_testing import wait_for

HERE = Path(__file__).resolve().parent
TORSION = str(Path(sys.executable).parent / "torsion")


def _cli(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen([TORSION, "campaign", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True, **kw)


def _rows(out: Path) -> list[dict]:
    return pq.read_table(out / "results.parquet").to_pylist()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small spec on two local workers (the default LocalCluster path)."""
    out = tmp_path_factory.mktemp("ref") / "out"
    res = campaign.run(campaign.loads(SMALL), out, workers=2)
    return out, res


def test_rows_columns_and_pictures(reference):
    out, res = reference
    rows = _rows(out)
    assert res["members"] == len(rows) == 9 and [r["member"] for r in rows] == list(range(9))
    cols = set(rows[0])
    for c in ("member", "law", "inertias[1]", "couplers[0].stiffness", "kp", "kd", "notch_w_rad_s", "cutoff_w_rad_s",
              "tr_mag_change_db", "tr_phase_change_deg", "gain_margin_db", "phase_margin_deg", "settling_time_s",
              "max_abs_command", "open_loop_peak_to_dip_db", "stable", "reason"):
        assert c in cols, c
    # the varied values are in the nominal (oz-in) units, within +-20 %
    assert all(0.8 * 55 <= r["couplers[0].stiffness"] <= 1.2 * 55 for r in rows)
    # lowpass with kd 0.003 is unstable on the nominal plant (phase margin -2.6 deg): rows with a reason
    low = [r for r in rows if r["law"] == "lowpass"]
    assert low and all(r["stable"] is False and r["reason"].startswith("unstable: largest |pole z|") and
                       r["phase_margin_deg"] < 0 and r["tr_mag_change_db"] is None for r in low)
    ok = [r for r in rows if r["law"] == "notch"]
    assert all(r["stable"] and r["reason"] == "" and r["tr_mag_change_db"] > 0 and r["settling_time_s"] > 0 for r in ok)
    assert len({r["worker"] for r in rows}) == 2
    for name in ("maps/notch.png", "maps/lowpass.png", "summary.csv", "summary.json", "report.md"):
        assert (out / name).is_file(), name
    summ = json.loads((out / "summary.json").read_text())
    notch_kd = [s for s in summ if s["law"] == "notch"]
    for s in notch_kd:
        sel = [r["tr_mag_change_db"] for r in ok if r["kd"] == s["gains"]["kd"]]
        assert s["figures"]["tr_mag_change_db"]["worst"] == max(sel)


def test_one_worker_same_rows(reference, tmp_path):
    out, _ = reference
    spec = campaign.loads(SMALL)
    res = campaign.run(spec, tmp_path / "one", workers=1)
    assert res["workers"] == 1
    same(results(_rows(tmp_path / "one")), results(_rows(out)), rel=0.0)     # member for member, bit for bit


def test_failing_members_are_rows():
    """An invalid drawn plant, an unstable loop and a solver error: rows with their reasons."""
    import dataclasses

    from torsion.campaign.member import run_member
    ms = campaign.members(campaign.loads(SMALL))
    bad = run_member(dataclasses.replace(ms[0], plant={**ms[0].plant, "inertias[1]": -0.001}))
    assert bad["stable"] is None and bad["reason"].startswith("parameter: parameter 'inertias[1]' must be > 0")
    unstable = run_member(ms[-1])            # lowpass, kd 0.003
    assert unstable["stable"] is False and unstable["reason"].startswith("unstable:")
    broken = run_member(dataclasses.replace(ms[0], dt_s=float("nan")))
    assert broken["stable"] is None and broken["reason"].startswith("error: "), broken["reason"]


def test_out_folder_rules(reference, tmp_path):
    out, _ = reference
    spec = campaign.loads(SMALL)
    with pytest.raises(campaign_store.StoreError, match="already holds a campaign .* --resume"):
        campaign.run(spec, out, workers=1)
    other = campaign.loads(SMALL.replace("seed: 7", "seed: 8"))
    with pytest.raises(campaign_store.StoreError, match="holds a campaign of another spec"):
        campaign.run(other, out, workers=1, resume=True)
    res = campaign.run(spec, out, workers=1, resume=True)        # nothing left: nothing computed
    assert res["members_run"] == 0 and res["finished"] == 9


def test_kill_9_then_resume(reference, tmp_path):
    ref_out, _ = reference
    spec_path = tmp_path / "small.yaml"
    spec_path.write_text(SMALL)
    out = tmp_path / "out"
    p = _cli(spec_path, "--out", out, "--workers", "1")
    try:
        wait_for(lambda: len(list((out / "parts").glob("m*.parquet"))) >= 3, timeout=240, interval=0.05)
    finally:
        os.killpg(p.pid, signal.SIGKILL)          # the campaign and its workers, at once
        p.wait(30)
    before = {f.name: f.read_bytes() for f in (out / "parts").glob("m*.parquet")}
    assert 3 <= len(before) < 9, f"kill came too late to test resume: {len(before)} of 9 finished"
    r = _cli(spec_path, "--out", out, "--workers", "1", "--resume")
    log = r.communicate(timeout=600)[0]
    assert r.returncode == 0, log
    assert f"({len(before)} finished before, {9 - len(before)} to run)" in log, log
    for name, data in before.items():            # kept, not recomputed (its file is untouched)
        assert (out / "parts" / name).read_bytes() == data
    rows = _rows(out)
    assert sorted(r["member"] for r in rows) == list(range(9))
    runs = {r["member"]: r["run"] for r in rows}
    done_before = {int(n[1:-8]) for n in before}
    assert all(runs[m] == 1 for m in done_before) and all(runs[m] == 2 for m in set(range(9)) - done_before)
    same(results(rows), results(_rows(ref_out)), rel=0.0)     # equal to the uninterrupted run's table


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_real_scheduler_and_two_worker_processes(reference, tmp_path):
    """dask scheduler and two dask worker processes, started as a lab's cluster would be."""
    ref_out, _ = reference
    bindir = Path(sys.executable).parent
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    procs = []
    logs = []

    def start(*cmd):
        fh = open(tmp_path / f"dask-{len(procs)}.log", "w")
        logs.append(fh)
        procs.append(subprocess.Popen([str(bindir / "dask"), *cmd], stdout=fh, stderr=subprocess.STDOUT,
                                      start_new_session=True))
        return procs[-1]

    try:
        start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")
        workers = [start("worker", addr, "--nworkers", "1", "--nthreads", "1", "--no-nanny", "--no-dashboard",
                         "--host", "127.0.0.1", "--name", f"w{i}") for i in range(2)]
        from dask.distributed import Client
        with Client(addr, timeout="60s") as c:
            c.wait_for_workers(2, timeout=120)
        res = campaign.run(campaign.loads(SMALL), tmp_path / "out", scheduler=addr)
        assert res["workers"] == 2
        rows = _rows(tmp_path / "out")
        pids = {int(r["worker"].rsplit(":", 1)[1]) for r in rows}
        assert pids == {w.pid for w in workers}, (pids, [w.pid for w in workers])   # both separate processes worked
        same(results(rows), results(_rows(ref_out)), rel=0.0)
    finally:
        for p in procs[::-1]:
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(10)
        for fh in logs:
            fh.close()


def test_missing_spec_is_one_line(tmp_path):
    r = subprocess.run([TORSION, "campaign", str(HERE / "missing.yaml"), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "cannot read campaign spec" in r.stderr


@pytest.mark.long
def test_unreachable_scheduler_is_one_line(tmp_path):
    """(long: the client tries for its 20 s connect timeout)"""
    spec = tmp_path / "s.yaml"
    spec.write_text(SMALL)
    r = subprocess.run([TORSION, "campaign", str(spec), "--out", str(tmp_path / "o"),
                        "--scheduler", f"tcp://127.0.0.1:{_free_port()}"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "cannot reach the dask scheduler" in r.stderr.strip().splitlines()[-1], r.stderr
