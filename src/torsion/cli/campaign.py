"""``torsion campaign``: every law of a spec on every plant of its uncertainty, on Dask.

    torsion campaign campaigns/robustness.yaml --out out/robustness            # LocalCluster, one worker per core
    torsion campaign campaigns/table3.yaml --out out/table3 --workers 1
    torsion campaign SPEC.yaml --out DIR --scheduler tcp://host:8786           # a running dask scheduler
    torsion campaign SPEC.yaml --out DIR --resume                              # continue a stopped campaign
    torsion campaign SPEC.yaml --out DIR --through-nodes                       # each member a composed run of the nodes

The spec (torsion.campaign.spec, docs/campaign.md) names the nominal parameter set, the uncertain
parameters with their distributions (uniform / normal / grid, with units), the laws with their gain
grids, the sweep plan and the figures. Each finished member is one Parquet file in DIR/parts at
once; DIR/results.parquet holds every row at the end, with DIR/maps/<law>.png, summary.csv and
report.md. A progress line gives members done, rate and ETA in wall seconds. Ctrl-C / SIGTERM stop
cleanly (exit 0, finished members kept); --resume continues, computing only the missing members.
"""
from __future__ import annotations

import signal
import sys
from argparse import Namespace

from torsion.cli._common import Subparsers


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser("campaign", help="robustness campaigns: laws x plant uncertainty on Dask, Parquet results",
                       description=__doc__.split("\n\n")[2])
    p.add_argument("spec", help="campaign spec YAML (see docs/campaign.md; shipped: campaigns/*.yaml)")
    p.add_argument("--out", required=True, help="output folder (new, or the stopped campaign's with --resume)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per core)")
    g.add_argument("--scheduler", default=None, help="address of a running dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true", help="continue the campaign in --out (same spec)")
    p.add_argument("--through-nodes", action="store_true",
                   help="run each member's sweeps through the real nodes: composed lockstep runs (torsion_ros "
                        "container: recorder, analyzer, the law's controller, plant), a ROS domain per worker, a bag "
                        "per sweep in DIR/members/m<member>/ (needs the workspace: . scripts/env.sh)")
    p.add_argument("--dry-run", action="store_true", help="print the members planned and exit")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def _stop(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run(args: Namespace) -> int:
    from torsion import campaign
    from torsion.cli._common import dump_json
    spec = campaign.load(args.spec)
    if args.workers is not None and args.workers < 1:
        raise campaign.SpecError(f"--workers must be >= 1, got {args.workers}")
    if args.dry_run:
        ms = campaign.members(spec)
        print(f"{spec.name}: {len(ms)} members; laws {[le.name for le in spec.laws]}; varied {list(spec.varied)}; "
              f"digest {spec.digest()}")
        for m in ms[:20]:
            print(f"  member {m.index}: {m.law} {m.gains} {m.plant}")
        return 0
    signal.signal(signal.SIGTERM, _stop)
    res = campaign.run(spec, args.out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                       through_nodes=args.through_nodes)
    if args.json:
        print(dump_json(res))
    else:
        how = "stopped" if res["stopped"] else "done"
        print(f"[campaign] {how}: {res['finished']}/{res['members']} members in {res['results']}; this run "
              f"{res['members_run']} members in {res['wall_s']:.1f} s ({res['members_per_min']:.1f} members/min, "
              f"{res['workers']} workers); report {res['report']}", file=sys.stderr)
    return 0
