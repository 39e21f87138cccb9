"""``torsion bench NAME [--json]``: run a benchmark of ``torsion.bench.NAME`` and print its figures.

Benchmarks: lockstep, realtime (foundation), controllers, sweep, record, rig, chirp.
Each prints one JSON object with ``--json``; keys end in their unit. Unless
ROS_DOMAIN_ID is set, a run claims a free domain in 101..200 for its nodes.
"""
from __future__ import annotations

import importlib
import pkgutil
from argparse import Namespace

import torsion.bench
from torsion.cli._common import Subparsers
from torsion.jsonio import dump_json


def _names() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(torsion.bench.__path__) if not m.name.startswith("_"))


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser("bench", help="benchmarks (print their figures; --json for one JSON object)")
    bs = p.add_subparsers(dest="bench", metavar="NAME")
    bs.required = True
    for name in _names():
        mod = importlib.import_module(f"torsion.bench.{name}")
        bp = bs.add_parser(name, help=(mod.__doc__ or "").strip().splitlines()[0])
        bp.add_argument("--json", action="store_true", help="print one JSON object")
        mod.add_arguments(bp)
        bp.set_defaults(func=run, bench_module=mod)


def run(args: Namespace) -> int:
    from torsion.bench._proc import claim_domain
    claim_domain()
    res = args.bench_module.run(args)
    if args.json:
        print(dump_json(res))
    else:
        for k, v in res.items():
            print(f"{k:>32}: {v:.6g}" if isinstance(v, float) else f"{k:>32}: {v}")
    return 0
