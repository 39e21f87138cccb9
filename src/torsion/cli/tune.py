"""``torsion tune KIND``: a law's gains for the worst case over a plant set, with margins on every plant.

    torsion tune notch --plants campaigns/robustness.yaml --out out/tune_notch
    torsion tune pd --fit out/fit/fit.json --samples 100 --confidence 0.95 --out out/tune_pd

KIND is notch (PD + notch: kp, kd, centre, width, depth), pd (kp, kd) or lowpass (kp, kd, corner).
The plants: a campaign spec's draws (``--plants``: its nominal set, parameters, seed and samples;
its laws are not used) or draws from a ``torsion fit`` result's covariance (``--fit``, within
``--confidence``). The tuning (torsion.tune.search) minimizes the largest TR magnitude change over
the plants (the campaign's exact sampled-loop figure) subject to, on every plant: the sampled loop
stable, gain margin >= --gain-margin-db, phase margin >= --phase-margin-deg, the -3 dB bandwidth
r -> th_a >= --min-bandwidth-rad-s (default: the starting design's on the nominal plant: as fast a
servo as today's), and with a limit (--command-limit; duty: 1) the largest |command| of a reference
step within it. It starts from, and is compared with, today's design on the nominal plant
(torsion.tune.starting_design, or --start FILE) on the same plants. --tradeoff tunes again for other
phase margins (the trade-off curve). Writes into --out the files of torsion.tune.report.
"""
from __future__ import annotations

import dataclasses
import sys
from argparse import Namespace
from pathlib import Path
from typing import Any

from torsion.cli._common import Subparsers, dump_json
from torsion.errors import UsageError
from torsion.model import INPUTS


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser("tune", help="robust gains: the worst case over a plant set (campaign draws or a fit's "
                                    "covariance) with margins on every plant", description=__doc__.split("\n\n")[2])
    p.add_argument("kind", choices=("notch", "pd", "lowpass"), help="the law to tune")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--plants", metavar="SPEC.yaml", help="a campaign spec: its plants (nominal set, parameters, "
                     "seed, samples)")
    src.add_argument("--fit", metavar="FIT.json", help="a torsion fit result: plants drawn from its covariance")
    p.add_argument("--confidence", type=float, default=0.95, help="--fit: draws inside this ellipsoid (default 0.95)")
    p.add_argument("--samples", type=int, default=100, help="--fit: number of plants (default 100)")
    p.add_argument("--seed", type=int, default=1, help="--fit: the draws' seed; also the search's (default 1)")
    p.add_argument("--params", help="the nominal set the start is designed on (default: the spec's, or the fit.yaml "
                   "beside FIT.json)")
    p.add_argument("--mode", choices=INPUTS, default="torque", help="command the law outputs")
    p.add_argument("--dt-s", type=float, default=1e-3, help="loop period, s (default 1e-3)")
    p.add_argument("--start", metavar="FILE", help="controller config to start from and compare with "
                   "(default: today's design, torsion.tune.starting_design)")
    p.add_argument("--gain-margin-db", type=float, default=6.0, help="on every plant, dB (default 6)")
    p.add_argument("--phase-margin-deg", type=float, default=30.0, help="on every plant, deg (default 30)")
    p.add_argument("--min-bandwidth-rad-s", type=float, default=None,
                   help="-3 dB bandwidth r -> th_a on every plant, rad/s (default: the start's on the nominal "
                        "plant; 0 = none)")
    p.add_argument("--command-limit", type=float, default=None,
                   help="|command| of a reference step, command unit (default: 1 for duty, else none)")
    p.add_argument("--tradeoff", default="45,60,70", help="other required phase margins to tune for, deg "
                   "(comma-separated; 'none')")
    p.add_argument("--maxiter", type=int, default=20, help="differential evolution generations per round (default 20)")
    p.add_argument("--out", required=True, help="folder to write (torsion.tune.report)")
    p.add_argument("--json", action="store_true", help="print tune.json")
    p.set_defaults(func=run)


def plant_set(args: Namespace) -> tuple[Any, str, list[Any], dict[str, Any]]:
    """(nominal DriveParams, its reference, the plants, a description with the figure settings)."""
    from torsion import params as params_mod
    from torsion.campaign import spec as spec_mod
    if args.plants:
        sp = spec_mod.load(args.plants)
        nominal, ref = sp.nominal, sp.params_ref
        plants = sp.drive_params()
        desc = {"source": f"campaign spec {args.plants}", "seed": sp.seed, "varied": list(sp.varied),
                "points": sp.figures.points, "step_amplitude_rad": sp.figures.step_amplitude_rad,
                "step_max_duration_s": sp.figures.step_max_duration_s}
    else:
        if args.samples < 1:
            raise UsageError(f"--samples must be >= 1, got {args.samples}")
        mapping, draws = spec_mod.load_fit(args.fit, args.confidence, where="--fit")
        beside = Path(args.fit).parent / "fit.yaml"
        ref = str(beside.resolve()) if beside.is_file() else ""
        if not ref and not args.params:
            raise UsageError(f"no fit.yaml beside {args.fit}: give the nominal set with --params")
        nominal = params_mod.from_mapping(mapping, name=str(mapping.get("name") or "fit"))
        x = draws.draw(args.seed, args.samples)
        plants = [spec_mod.plant_params(mapping, dict(zip(draws.paths, row)), f"fit-plant{i}")
                  for i, row in enumerate(x)]
        desc = {"source": f"fit {args.fit}, {args.confidence:g} ellipsoid", "seed": args.seed,
                "varied": list(draws.paths), "points": 25, "step_amplitude_rad": 0.1, "step_max_duration_s": 30.0}
    if args.params:
        ref = args.params if args.params in params_mod.builtin_names() else str(Path(args.params).resolve())
        nominal = params_mod.load(args.params)
    if nominal.m != 2:
        raise UsageError(f"the TR figures are defined for two inertias; {nominal.name!r} has {nominal.m}")
    desc["count"] = len(plants)
    desc["nominal"] = nominal.name
    return nominal, ref, plants, desc


def run(args: Namespace) -> int:
    import numpy as np

    from torsion.figures import bandwidth_rad_s
    from torsion.laws.closed_loop import sampled_loop
    from torsion.laws.config import LAW_KEYS, read_node_yaml, write_controller_file
    from torsion.model import ChainModel
    from torsion.tune import report, starting_design
    from torsion.tune.loops import LoopSet
    from torsion.tune.search import Requirements, law_of, tune, worst
    from torsion.tune.space import space

    def log(msg: str) -> None:
        print(f"[tune] {msg}", file=sys.stderr, flush=True)
    nominal, ref, plants, desc = plant_set(args)
    if args.start:
        start = read_node_yaml(args.start)
        keys = LAW_KEYS.get(str(start.get("law")), {})
        start = {k: v for k, v in start.items() if k in keys or k in ("law", "params")}
    else:
        start = starting_design(args.kind, nominal, ref or nominal.name, mode=args.mode, dt_s=args.dt_s)
    sp = space(args.kind, nominal, ref or nominal.name, start, mode=args.mode, dt_s=args.dt_s)
    start = sp.config(sp.coordinates(start))     # the start as the space spells it (clipped to its box)
    start_law = law_of(sp, sp.coordinates(start))
    bw = args.min_bandwidth_rad_s
    if bw is None:
        bw = bandwidth_rad_s(sampled_loop(ChainModel(nominal, args.mode), start_law, args.dt_s))
    limit = args.command_limit if args.command_limit is not None else (1.0 if args.mode == "duty" else 0.0)
    req = Requirements(args.gain_margin_db, args.phase_margin_deg, limit, bw)
    log(f"{len(plants)} plants ({desc['source']}); computing their fixed parts")
    loops = LoopSet(plants, args.mode, args.dt_s, points=desc["points"], step_amplitude_rad=desc["step_amplitude_rad"],
                    step_max_duration_s=desc["step_max_duration_s"])
    log(f"tuning {args.kind} for the worst case: gain margin >= {req.gain_margin_db:g} dB, phase margin >= "
        f"{req.phase_margin_deg:g} deg, bandwidth >= {bw:.4g} rad/s" + (f", |command| <= {limit:g}" if limit else ""))
    out = tune(sp, loops, req, start, seed=args.seed, maxiter=args.maxiter, log=log)
    out.figures = loops.figures(law_of(sp, out.x), command=True)
    start_figs = loops.figures(start_law, command=True)
    tradeoff: list[dict[str, Any]] = [{"phase_margin_deg": req.phase_margin_deg, "worst_tr_db": worst(out.figures),
                 "median_tr_db": float(np.median([f.tr_mag_change_db for f in out.figures])),
                 "feasible": out.feasible, "config": out.config}]
    pms = [] if args.tradeoff.strip().lower() == "none" else [float(v) for v in args.tradeoff.split(",") if v.strip()]
    for pm in pms:
        if pm == req.phase_margin_deg:
            continue
        r2 = Requirements(req.gain_margin_db, pm, req.command_limit, req.min_bandwidth_rad_s)
        log(f"trade-off: phase margin >= {pm:g} deg")
        o2 = tune(sp, loops, r2, out.config, seed=args.seed, maxiter=max(5, args.maxiter // 2), log=log)
        tradeoff.append({"phase_margin_deg": pm, "worst_tr_db": worst(o2.figures),
                         "median_tr_db": float(np.median([f.tr_mag_change_db for f in o2.figures])),
                         "feasible": o2.feasible, "config": o2.config})
    tradeoff.sort(key=lambda t: t["phase_margin_deg"])
    # a design that meets a stricter phase margin meets every looser one: where the search for the
    # looser one found worse, the stricter design is the answer for it too
    for i in range(len(tradeoff) - 2, -1, -1):
        better = tradeoff[i + 1]
        if better["feasible"] and (not tradeoff[i]["feasible"] or better["worst_tr_db"] < tradeoff[i]["worst_tr_db"]):
            tradeoff[i] = {**better, "phase_margin_deg": tradeoff[i]["phase_margin_deg"], "from_stricter": True}
    main = next(t for t in tradeoff if t["phase_margin_deg"] == req.phase_margin_deg)
    if main.get("from_stricter"):
        x = sp.coordinates(main["config"])
        figs = loops.figures(law_of(sp, x), command=True)
        out = dataclasses.replace(out, config=sp.config(x), x=x, figures=figs,
                                  feasible=bool(np.all(req.slacks(figs) >= 0)),
                                  message=f"{out.message}; a design tuned for a larger phase margin is better "
                                          "and meets this one too")
    folder = Path(args.out)
    head = (f"# torsion tune {args.kind} ({desc['source']}, {len(plants)} plants): worst-case TR magnitude change "
            f"{worst(out.figures):.4g} dB (start {worst(start_figs):.4g} dB); "
            f"gain margin >= {req.gain_margin_db:g} dB, "
            f"phase margin >= {req.phase_margin_deg:g} deg on every plant: "
            f"{'met' if out.feasible else 'NOT met'}. Designed at period_s {args.dt_s:g} s.\n")
    tuned_file = write_controller_file(folder / f"{args.kind}_tuned.yaml", out.config, head)
    start_file = write_controller_file(folder / f"{args.kind}_start.yaml", start,
                                       f"# the design torsion tune {args.kind} started from and compares with\n")
    files = {"tuned": str(tuned_file), "start": str(start_file), "json": str(folder / "tune.json"),
             "report": str(folder / "report.md"), "figure": str(folder / "tune.png")}
    s = report.summary(args.kind, start, start_figs, out, req, desc, tradeoff, files)
    (folder / "tune.json").write_text(dump_json(s) + "\n")
    (folder / "report.md").write_text(report.report_md(s))
    report.figure(s, folder / "tune.png")
    if args.json:
        print(dump_json(s))
    else:
        t, st = s["tuned_figures"], s["start_figures"]
        print(f"{args.kind} tuned over {len(plants)} plants: worst TR magnitude change "
              f"{t['tr_mag_change_db']['worst']:.3f} dB (start {st['tr_mag_change_db']['worst']:.3f} dB), "
              f"median {t['tr_mag_change_db']['median']:.3f} dB; "
              f"min gain margin {t['gain_margin_db']['worst']:.3g} dB, "
              f"min phase margin {t['phase_margin_deg']['worst']:.3g} deg: requirements "
              f"{'met on every plant' if out.feasible else 'NOT met on every plant'}")
        print(f"wrote {tuned_file}, {folder / 'report.md'}, {folder / 'tune.png'}")
    return 0 if out.feasible else 1
