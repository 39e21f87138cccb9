"""Benchmark: members per minute on one and on two local workers, same spec, same results.

    python -m torsion.campaign.bench                    # the shipped robustness spec's linear laws, 20 plants
    python -m torsion.campaign.bench --samples 40 --rounds 3 --json

Runs the spec alternately on 1 and on 2 local workers (``--rounds`` each, interleaved), and
prints each run's members per minute (members / wall seconds from the cluster being up to the
last row: the cluster's start-up, a few seconds whatever the spec, is printed apart), how busy the
workers were (the members' wall time over workers x run wall time), the median
rate of each, their ratio, and the largest relative difference between any figure of the two
tables (the results must be identical). Say the machine's load when quoting it (printed).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import tempfile
from pathlib import Path
from typing import Any

import yaml


def _spec_text(samples: int, laws: list[str]) -> str:
    root = Path(__file__).resolve().parents[3]
    doc = yaml.safe_load((root / "campaigns" / "robustness.yaml").read_text())
    doc["samples"] = samples
    doc["laws"] = [le for le in doc["laws"] if le["law"] in laws]
    doc["campaign"] = "bench"
    return yaml.safe_dump(doc, sort_keys=False)


def _max_rel_diff(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> float:
    from torsion.campaign.columns import BOOKKEEPING
    worst = 0.0
    for ra, rb in zip(a, b):
        for k, x in ra.items():
            if k in BOOKKEEPING:
                continue
            y = rb[k]
            if isinstance(x, float) and isinstance(y, float):
                if math.isfinite(x) and math.isfinite(y):
                    worst = max(worst, abs(x - y) / max(abs(x), abs(y), 1e-300))
                elif x != y:
                    return math.inf
            elif x != y:
                return math.inf
    return worst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=20, help="plants per gain combination (default 20)")
    ap.add_argument("--laws", default="p,notch,lowpass,modal", help="laws of the robustness spec to run")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    import pyarrow.parquet as pq

    from torsion import campaign
    spec = campaign.loads(_spec_text(a.samples, a.laws.split(",")))
    n = len(campaign.members(spec))
    rates: dict[int, list[float]] = {1: [], 2: []}
    busy: dict[int, list[float]] = {1: [], 2: []}
    startup: dict[int, list[float]] = {1: [], 2: []}
    tables: dict[int, list[dict[str, Any]]] = {}
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="torsion-campaign-bench-") as tmp:
        for r in range(a.rounds):
            for w in (1, 2) if r % 2 == 0 else (2, 1):
                out = Path(tmp) / f"r{r}-w{w}"
                res = campaign.run(spec, out, workers=w)
                rates[w].append(60.0 * res["members_run"] / res["compute_wall_s"])
                startup[w].append(res["startup_s"])
                rows = pq.read_table(out / "results.parquet").to_pylist()
                # share of the workers' wall time spent inside members (1 = the scheduler keeps them fed)
                busy[w].append(sum(r["compute_s"] for r in rows) / (w * res["compute_wall_s"]))
                tables.setdefault(w, rows)
    med = {w: statistics.median(v) for w, v in rates.items()}
    doc = {"members": n, "rounds": a.rounds, "members_per_min_1_worker": med[1], "members_per_min_2_workers": med[2],
           "ratio_2_over_1": med[2] / med[1], "runs_members_per_min": {str(k): v for k, v in rates.items()},
           "startup_s": {str(k): v for k, v in startup.items()},
           "busy_fraction": {str(k): v for k, v in busy.items()},
           "max_rel_difference": _max_rel_diff(tables[1], tables[2]), "cpu_count": os.cpu_count(),
           "loadavg_before": load0, "loadavg_after": os.getloadavg()}
    if a.json:
        print(json.dumps(doc, indent=2))
    else:
        print(f"{n} members per run, {a.rounds} rounds interleaved, {os.cpu_count()} cores, load before "
              f"{load0[0]:.2f} after {doc['loadavg_after'][0]:.2f}")
        for w in (1, 2):
            print(f"  {w} worker(s): median {med[w]:.1f} members/min (runs {', '.join(f'{v:.1f}' for v in rates[w])}; "
                  f"start-up {statistics.median(startup[w]):.1f} s; "
                  f"workers busy {statistics.median(busy[w]):.0%} of the time)")
        print(f"  ratio 2/1 workers: {doc['ratio_2_over_1']:.2f}; largest relative difference of any figure: "
              f"{doc['max_rel_difference']:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
