"""Campaigns: every law of a spec on every plant of its uncertainty, on Dask, into a Parquet table.

* :mod:`torsion.campaign.spec`    the spec (YAML) and its validation, plants and gain grids
* :mod:`torsion.campaign.member`  one member's figures (torsion.figures, as ``torsion report thesis``)
* :mod:`torsion.campaign.nodes`   --through-nodes: a member as a composed lockstep run of the nodes
* :mod:`torsion.campaign.execute` members on dask.distributed (LocalCluster or a running scheduler)
* :mod:`torsion.campaign.store`   one Parquet file per finished member; resume
* :mod:`torsion.campaign.pictures` robustness maps, summaries, report.md
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

from torsion import params as params_mod
from torsion.campaign.columns import gain_type, schema
from torsion.campaign.member import Member
from torsion.campaign.spec import Spec, SpecError, load, loads


def members(spec: Spec) -> list[Member]:
    """Every member in order: for each law, each gain combination, each plant."""
    nominal = params_mod.to_mapping(spec.nominal)
    plants = spec.plants()
    out: list[Member] = []
    for le in spec.laws:
        for combo in le.combinations():
            for plant in plants:
                out.append(Member(len(out), le.name, le.law, le.dt_s, combo, plant, nominal, spec.params_ref,
                                  spec.figures))
    return out


def table_schema(spec: Spec) -> Any:  # a pyarrow.Schema
    from torsion.laws.config import LAW_KEYS
    values: dict[str, list[Any]] = {}
    for le in spec.laws:
        for k, (d, _) in LAW_KEYS[le.law].items():
            values.setdefault(k, []).extend([d, *le.gains.get(k, [])])
    return schema(spec.varied, {k: gain_type(v) for k, v in values.items()})


def run(spec: Spec, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
        resume: bool = False, through_nodes: bool = False) -> dict[str, Any]:
    """Run (or continue) a campaign into ``out``; returns a summary (see torsion.cli.campaign)."""
    from torsion.campaign.execute import Progress, execute
    from torsion.campaign.store import Store
    todo_all = members(spec)
    if through_nodes:       # each member a composed run of the nodes, its bag in DIR/members/m<member>
        from torsion.campaign.nodes import check_workspace
        check_workspace()
        nodes_dir = str((Path(out) / "members").resolve())
        todo_all = [dataclasses.replace(m, nodes_dir=nodes_dir) for m in todo_all]
    store = Store(out, table_schema(spec))
    plan = {"name": spec.name, "members": len(todo_all), "laws": [le.name for le in spec.laws],
            "varied": list(spec.varied), "seed": spec.seed, "through_nodes": through_nodes}
    run_no = store.open(spec.digest(), spec.text, plan, resume)
    done = store.done()
    todo = [m for m in todo_all if m.index not in done]
    progress = Progress(len(todo_all), len(done), laws=[m.law for m in todo])
    where = f"scheduler {scheduler}" if scheduler else f"{workers or 'one per core'} local workers"
    where += ", each member through the nodes (composed runs, bags in DIR/members)" if through_nodes else ""
    print(f"[campaign] {spec.name}: {len(todo_all)} members ({len(done)} finished before, {len(todo)} to run), "
          f"run {run_no}, {where}", flush=True)
    t0 = time.time()
    ex: dict[str, Any] = {"workers": 0, "startup_s": 0.0, "compute_wall_s": 0.0}
    stopped = False
    try:
        if todo:
            ex = execute(todo, run_no, store.write, progress, workers=workers, scheduler=scheduler,
                         tag=f"{spec.digest()}-r{run_no}")
    except KeyboardInterrupt:
        stopped = True
    n_workers = ex["workers"] or progress.workers        # stopped: the workers it had
    wall = time.time() - t0
    table = store.consolidate()
    store.finish_run(wall_s=wall, members_run=progress.done, workers=n_workers, scheduler=scheduler or "local",
                     stopped=stopped)
    from torsion.campaign.pictures import write_pictures
    pics = write_pictures(spec, table, Path(out), wall_s=wall, members_run=progress.done, workers=n_workers)
    return {"members": len(todo_all), "finished": table.num_rows, "run": run_no, "members_run": progress.done,
            "wall_s": wall, "members_per_min": 60 * progress.done / wall if wall > 0 else 0.0, "workers": n_workers,
            "startup_s": ex["startup_s"], "compute_wall_s": ex["compute_wall_s"],
            "stopped": stopped, "results": str(Path(out) / "results.parquet"), **pics}


__all__ = ["Spec", "SpecError", "load", "loads", "members", "run", "table_schema"]
