"""A campaign member through the real nodes (``torsion campaign --through-nodes``).

Each closed-loop stepped-sine sweep of the member runs as one composed lockstep run of the
bench's nodes: the ``torsion_ros`` container with ``recorder analyzer <law>_controller plant`` in
one process (one hot loop; real DDS topics, Fast DDS intra-process delivery), in a ROS domain of
the worker's own, recorded as a bag:

    DIR/members/m<member>/plant.yaml              the member's plant (the nominal set with its varied values)
    DIR/members/m<member>/sweep<i>/params.yaml    the run's parameters, one section per node
    DIR/members/m<member>/sweep<i>/bag/           the rosbag2 MCAP bag (state, command, reference, excitation,
                                                  frequency_point, frequency_response, controller_status)
    DIR/members/m<member>/sweep<i>/analyzer.json  the analyzer's result (its points' gain and phase)
    DIR/members/m<member>/sweep<i>/container.log  the container's output
    DIR/members/m<member>/sweep<i>/run.json       its ROS_DOMAIN_ID, worker and container pids, exit code, wall s

The sweeps are the ones a core ``swept`` member makes without closed-loop refinement
(``sweep: {refine_tol: 0}``), each from rest (torsion.figures.tr_figures -> tr_metrics ->
torsion.laws.closed_loop.resonance_metrics, each frequency measured once): sweep1 the TR band,
sweep2 the slope pair at w_ar/10, sweep3 the asymptote level at 10 w_r. The analyzer runs exactly
the frequencies and the plan of the core sweep (:func:`torsion.figures.sweep_plan`: the law
kind's settling and measuring, at the reference), and the member's TR figures are computed from
its points by the same function as a core member's (:func:`torsion.figures.tr_figures`). The
closed-loop refinement (golden-section steps on the measured extrema, one measured point each)
is not run through the nodes: each step would be a composed run of its own. The other figures
(open-loop band, poles and margins of the sampled loop, step response) are the core's, from the
member's model. The analyzer's reference carries the sine's exact derivatives (r', r''), as in
the core's sample-by-sample sweep of a nonlinear law; the core's linear-law sweeps drive
reference.position only, so for a law that reads reference.velocity (p, notch, lowpass with
kd != 0) the node figures are those of the loop with a rate reference
(``torsion.laws.closed_loop.SampledLoop.response(derivatives=True)``).

Domains: each worker process claims one ROS_DOMAIN_ID for its life (torsion.bench._proc.
claim_domain: an flock'ed /tmp file, the mechanism the tests and benchmarks use; never the
environment's ROS_DOMAIN_ID, which every worker would share) and passes the lock to each container
it starts, so the domain stays claimed while any of its containers lives. A worker runs one
member at a time, so parallel members never share a domain. Discovery is limited to localhost
unless ROS_AUTOMATIC_DISCOVERY_RANGE is set.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import time
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from torsion.errors import TorsionError

if TYPE_CHECKING:
    from torsion.campaign.member import Member
    from torsion.laws.base import Law
    from torsion.params import DriveParams

#: ROS domains the campaign's workers claim (the tests claim 1..100)
DOMAINS = (101, 229)
#: topics recorded in each member's bag
TOPICS = ",".join(f"{t}:torsion_msgs/msg/{m}" for t, m in (
    ("state", "State"), ("command", "Command"), ("reference", "Reference"), ("excitation", "Excitation"),
    ("frequency_point", "FrequencyPoint"), ("frequency_response", "FrequencyResponse"),
    ("controller_status", "ControllerStatus")))
#: a container whose log has not grown for this long (wall s) is stalled and stopped: the analyzer
#: logs every point (and every 10 s of a long one), so a run of any length is allowed while it moves
STALL_S = 300.0

_DOMAIN: int | None = None


class NodeRunError(TorsionError, RuntimeError):
    """The composed run did not give a result (container exit, time-out)."""


def member_domain() -> int:
    """This process's ROS domain (claimed on first use, held for the life of the process)."""
    global _DOMAIN
    if _DOMAIN is None:
        from torsion.bench._proc import claim_domain
        _DOMAIN = claim_domain(*DOMAINS, honour_env=False, seed=os.getpid(), set_env=False)
    return _DOMAIN


def member_dir(m: Member) -> Path:
    return Path(m.nodes_dir) / f"m{m.index:07d}"


def check_workspace() -> None:
    """One-line error when the nodes are not installed (the workspace is not sourced)."""
    from torsion.bench._proc import executable
    executable("torsion_ros", "container")


def _float_keys(kind: str, cfg: dict[str, Any]) -> dict[str, Any]:
    """The law's parameters as the controller node declares them (a float key gets a float)."""
    from torsion.laws.config import LAW_KEYS
    out: dict[str, Any] = {}
    for k, v in cfg.items():
        d = LAW_KEYS[kind][k][0]
        if isinstance(d, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        elif isinstance(d, list) and isinstance(v, (list, tuple)):
            v = [float(x) for x in v]
        out[k] = v
    return out


def sections(m: Member, law: Law, plan: Any, folder: Path) -> tuple[list[str], dict[str, dict[str, Any]]]:
    """(the container's nodes in data-flow order, one params section per node)."""
    from torsion.laws.config import LAW_KEYS
    cfg = {k: d for k, (d, _) in LAW_KEYS[m.law_kind].items()}
    cfg.update(m.gains)
    ctl = f"{m.law_kind}_controller"
    plant_file = str(folder.parent / "plant.yaml")
    sec: dict[str, dict[str, Any]] = {
        "recorder": {"bag": str(folder / "bag"), "topics": TOPICS},
        "analyzer": {"injection": "reference", "input": law.mode, "control_period_s": m.dt_s,
                     "frequencies_rad_s": ",".join(repr(float(w)) for w in plan.frequencies_rad_s),
                     "w_min_rad_s": plan.w_min_rad_s, "w_max_rad_s": plan.w_max_rad_s,
                     "amplitude": plan.amplitude, "settle_s": plan.settle_s, "settle_periods": plan.settle_periods,
                     "settle_tol": plan.settle_tol, "max_settle_s": plan.max_settle_s,
                     "measure_periods": plan.measure_periods, "refine": plan.refine,
                     "output_limit": plan.output_limit, "command_limit": plan.command_limit,
                     "divergence_growth": plan.divergence_growth, "params": plant_file,
                     "result_file": str(folder / "analyzer.json"), "wait_subscribers": 1, "start_delay_s": 0.2},
        ctl: {"law": m.law_kind, "params": m.nominal_ref, "reference_lockstep": True,
              **_float_keys(m.law_kind, cfg)},
        "plant": {"params": plant_file, "input": law.mode, "mode": "lockstep", "control_period_s": m.dt_s,
                  "wait_for_subscribers": 3, "joint_states_every": 0},
    }
    return ["recorder", "analyzer", ctl, "plant"], sec


def _reason(log: str, code: int | None) -> str:
    """The container's own words: its last FATAL / ERROR line, else its last line."""
    lines = [ln.strip() for ln in log.splitlines() if ln.strip()]
    bad = [ln for ln in lines if "[FATAL]" in ln or "[ERROR]" in ln or "Error" in ln]
    last = (bad or lines or ["no output"])[-1]
    return f"container exited {code}: {last[:300]}"


def _wait(proc: Any) -> int | None:
    """The container's exit code, or None when its log stopped growing for STALL_S."""
    size, moved = -1, time.monotonic()
    while True:
        code = proc.popen.poll()
        if code is not None:
            return int(code)
        now = time.monotonic()
        n = proc.log_path.stat().st_size
        if n != size:
            size, moved = n, now
        elif now - moved > STALL_S:
            return None
        time.sleep(0.5)


class NodeSweep:
    """fn(w) -> a SweepResult-like object (status, reason, points with w_rad_s and
    estimate.response): the analyzer's result of one composed run at frequencies ``w``."""

    def __init__(self, m: Member, plant: DriveParams, law: Law) -> None:
        self.m, self.plant, self.law = m, plant, law
        self.runs = 0

    def __call__(self, w: np.ndarray, snap_tol: float = 0.0) -> SimpleNamespace:
        from torsion import figures as F
        from torsion import params as params_mod
        from torsion.bench._proc import Proc, domain_lock_fd
        from torsion.bench.lockstep import write_params
        from torsion.model import ChainModel
        if snap_tol:        # the analyzer snaps with the plan's default only: no refinement through the nodes
            raise NodeRunError(f"nodes: a sweep with snap_tol {snap_tol:g} (closed-loop refinement) is not run "
                               "through the nodes")
        m = self.m
        self.runs += 1
        top = member_dir(m)
        if self.runs == 1:
            if top.exists():                      # a member an interrupted run started: from scratch
                shutil.rmtree(top)
            top.mkdir(parents=True)
            (top / "plant.yaml").write_text(yaml.safe_dump(params_mod.to_mapping(self.plant), sort_keys=False))
        folder = top / f"sweep{self.runs}"
        folder.mkdir()
        s = F.sweep_defaults(self.law, m.figures.sweep)
        loop = None
        if F.is_linear(self.law):          # the closed-form loop gives a linear law's settling (settle_s None)
            from torsion.fr.blocksim import reference_loop
            loop = reference_loop(ChainModel(self.plant, self.law.mode), self.law, m.dt_s)
        plan = F.sweep_plan(self.law, m.dt_s, w, s, 0.0, loop)
        nodes, sec = sections(m, self.law, plan, folder)
        pf = write_params(folder / "params.yaml", sec)
        domain = member_domain()
        fd = domain_lock_fd(domain)
        env = {"ROS_DOMAIN_ID": str(domain),
               "ROS_AUTOMATIC_DISCOVERY_RANGE": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") or "LOCALHOST"}
        proc = Proc("torsion_ros", "container", args=[*nodes, "--until", "analyzer", "--ros-args", "--params-file",
                                                      str(pf)], env=env, log_dir=folder,
                    pass_fds=() if fd is None else (fd,))
        t0 = time.monotonic()
        try:
            code = _wait(proc)
        finally:
            proc.stop()
        log = proc.log()
        (folder / "run.json").write_text(json.dumps(
            {"ros_domain_id": domain, "worker_pid": os.getpid(), "container_pid": proc.pid, "exit_code": code,
             "wall_s": time.monotonic() - t0, "nodes": nodes}, indent=1))
        if code is None:
            raise NodeRunError(f"nodes: the container wrote nothing for {STALL_S:g} s (stalled): stopped; "
                               f"{_reason(log, None)}")
        result_file = folder / "analyzer.json"
        if not result_file.is_file():
            raise NodeRunError(f"nodes: {_reason(log, code)}")
        res = json.loads(result_file.read_text())
        pts = [SimpleNamespace(w_rad_s=p["w_rad_s"], estimate=SimpleNamespace(
            response=10.0 ** (p["gain_db"] / 20.0) * np.exp(1j * math.radians(p["phase_deg"]))))
            for p in res["points"]]
        if res["status"] == "complete" and code != 0:
            raise NodeRunError(f"nodes: {_reason(log, code)}")
        return SimpleNamespace(status=res["status"], reason=res.get("reason", ""), points=pts)


def node_response(m: Member, plant: DriveParams, law: Law) -> Any:
    """The member's closed-loop response r -> th_a measured through the nodes
    (a :class:`torsion.figures.Measured`: one composed run per call)."""
    from torsion import figures as F
    s = F.sweep_defaults(law, m.figures.sweep)
    return F.Measured(NodeSweep(m, plant, law), 0.0, int(s["cluster"]))


__all__ = ["DOMAINS", "TOPICS", "NodeRunError", "NodeSweep", "check_workspace", "member_dir", "member_domain",
           "node_response", "sections"]
