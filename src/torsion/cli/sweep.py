"""``torsion sweep RUN.yaml [RUN2.yaml ...]``: a frequency-response sweep through the nodes, from a run file.

    torsion sweep runs/smc.yaml                                   # the run file's folder (out:)
    torsion sweep runs/open_loop.yaml runs/re.yaml runs/smc.yaml --out bags --replace
    torsion sweep --params myrig.yaml --controller notch_my.yaml --out out/my
    torsion sweep --replay out/my --out out/my-again            # the run a bag recorded, again

A run file (torsion.runs.spec: keys and meaning) names the plant (a parameter set in lockstep; the rig
emulator with a parameter set and its drive pole; or the rig's serial ports), the controller (a
shipped law config or a controller YAML such as ``torsion design``'s, as written), the sweep (the
analyzer's parameters) and the output folder. The nodes run composed in one process (the
``torsion_ros`` container; ``--separate``: one process per node), the recorder records the bag,
and the run's folder gets ``bode.png``/``.svg``/``.csv``/``.json`` and ``report.md`` (recomputed
offline from the bag, as ``torsion bode`` does: the measured loop against the predicted loop, the
one ``torsion bode --law`` and ``torsion closed-loop`` use, and against the loop without the remedy),
``analyzer.json`` (the online result), ``params.yaml`` (every node's section) and the nodes' logs.

Several run files are independent runs: they run as parallel processes, ``--jobs`` at a time (default
one per core), longest first (by the planned sweep: its simulated seconds at ~0.1 ms of CPU a lockstep
step, a realtime run's seconds as they are; so the last to start is a short one), each on a ROS domain
of its own, each folder as a run of its own would write it; with
one file ``--out`` is the run's folder, with several each run goes to ``--out/<file stem>``. A folder
that holds a run is refused (``--replace``: replaced). ROS_DOMAIN_ID: a single run honours yours;
otherwise each run claims a free one (an flock'ed /tmp file, as the tests and benchmarks do).

``--replay BAG``: the run a bag recorded (its recipe, torsion.runs.recipe: every file inlined), again:
the recipe's run file and its parameter set(s) and controller YAML are written out and run as a run
file is, into ``--out`` (default ``BAG-replay``), which also gets them in ``replay/``. A lockstep run
measures what the original measured, point for point. An emulator run replays on a new emulator;
a rig run only on the ports given with ``--ports MOTOR,LOAD,DRIVE`` (the recorded ones are another
bench's, and a rig moves). A bag without a recipe, or with one of another recipe_version, is refused.
"""
from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import threading
import time
from argparse import Namespace
from pathlib import Path
from typing import Any

from torsion.cli._common import Subparsers
from torsion.errors import UsageError
from torsion.model import INPUTS
from torsion.runs.spec import RunSpec, build_run, load_run
from torsion.sim.injection import INJECTIONS


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser("sweep", help="sweep a loop through the nodes from a run file: bag, Bode plot, report",
                       description=__doc__.split("\n\n")[2])
    p.add_argument("runs", nargs="*", metavar="RUN.yaml", help="run file(s) (torsion.runs.spec; runs/*.yaml)")
    p.add_argument("--out", help="the run's folder (several runs: their parent folder)")
    p.add_argument("--separate", action="store_true", help="each node its own process (default: composed)")
    p.add_argument("--jobs", type=int, default=0, help="runs at a time (default: one per core)")
    p.add_argument("--replace", action="store_true", help="replace a run already in an output folder")
    p.add_argument("--quick", action="store_true", help="fewer points (points per decade x 0.3, no refinement)")
    p.add_argument("--replay", metavar="BAG",
                   help="run again the run BAG recorded (from its recipe alone); --out default BAG-replay")
    p.add_argument("--ports", metavar="MOTOR,LOAD,DRIVE", help="--replay of a rig run: this bench's serial ports")
    g = p.add_argument_group("a run without a file (the common case)")
    g.add_argument("--params", help="plant parameter set (built-in name or YAML)")
    g.add_argument("--controller", help="controller: a shipped law config (p, notch, smc ...) or a YAML file")
    g.add_argument("--input", choices=INPUTS, help="plant input (default: the law's mode)")
    g.add_argument("--period-s", type=float, default=None, help="control period, s (default 1e-3)")
    g.add_argument("--injection", choices=list(INJECTIONS),
                   help="default: reference with a controller, plant_input without")
    g.add_argument("--w-min-rad-s", type=float, default=None, help="band start, rad/s")
    g.add_argument("--w-max-rad-s", type=float, default=None, help="band end, rad/s")
    g.add_argument("--points-per-decade", type=float, default=None)
    g.add_argument("--frequencies-rad-s", help="comma-separated frequencies, rad/s (instead of the band)")
    g.add_argument("--amplitude", type=float, default=None, help="excitation amplitude (the injection point's unit)")
    g.add_argument("--title", default=None, help="plot title")
    p.set_defaults(func=run)


def _flag_run(args: Namespace) -> dict[str, Any]:
    plant: dict[str, Any] = {}
    for key, val in (("params", args.params), ("input", args.input), ("period_s", args.period_s)):
        if val is not None:
            plant[key] = val
    sweep: dict[str, Any] = {}
    for key, val in (("injection", args.injection), ("w_min_rad_s", args.w_min_rad_s),
                     ("w_max_rad_s", args.w_max_rad_s), ("points_per_decade", args.points_per_decade),
                     ("frequencies_rad_s", args.frequencies_rad_s), ("amplitude", args.amplitude)):
        if val is not None:
            sweep[key] = val
    data: dict[str, Any] = {"plant": plant, "sweep": sweep}
    if args.controller:
        data["controller"] = args.controller
    if args.title is not None:
        data["title"] = args.title
    return data


FLAGS = ("params", "controller", "input", "period_s", "injection", "w_min_rad_s", "w_max_rad_s",
         "points_per_decade", "frequencies_rad_s", "amplitude", "title")


def specs(args: Namespace) -> list[RunSpec]:
    flags = [f"--{f.replace('_', '-')}" for f in FLAGS if getattr(args, f) is not None]
    if args.ports is not None and args.replay is None:
        raise UsageError("--ports is for --replay of a rig run (a run file names its ports)")
    if args.replay is not None:
        if args.runs or flags or args.quick:
            extra = [*args.runs, *flags, *(["--quick"] if args.quick else [])]
            raise UsageError(f"--replay runs what the bag ran: not with {', '.join(extra)}")
        return [replay_spec(args)]
    if args.runs and flags:
        raise UsageError(f"give run files or {', '.join(flags)}, not both (put them in the run file)")
    if not args.runs and not flags:
        raise UsageError("name a run file (runs/*.yaml) or the run with --params/--controller (--help)")
    if args.runs:
        out = [load_run(r, quick=args.quick) for r in args.runs]
        names = [s.name for s in out]
        if len(set(names)) != len(names) and args.out:
            raise UsageError(f"run files with the same name {names}: their folders under --out would clash")
        return out
    name = Path(args.controller).stem if args.controller else "open_loop"
    return [build_run(_flag_run(args), src="command line", base=Path.cwd(), name=name, quick=args.quick)]


def replay_folder(args: Namespace) -> Path:
    """Where a replay's run goes: --out, else the bag's folder + '-replay'."""
    return Path(args.out) if args.out else Path(str(Path(args.replay)).rstrip("/") + "-replay")


def replay_spec(args: Namespace) -> RunSpec:
    """The run the bag ``args.replay`` recorded, rebuilt from its recipe alone: the recipe's run file
    and files written to a staging folder beside the run's (into its ``replay/`` once it has run),
    then read as any run file is (torsion.runs.spec.load_run)."""
    from torsion.runs import recipe as R
    from torsion.runs.execute import check_out
    rec = R.require_recipe(args.replay)
    args.separate = args.separate or bool(rec.get("separate"))   # the nodes as the original ran them
    ports = None
    if args.ports is not None:
        items = [x.strip() for x in args.ports.split(",")]
        if len(items) != 3 or not all(items):
            raise UsageError(f"--ports must be MOTOR,LOAD,DRIVE (three serial ports), got {args.ports!r}")
        ports = (items[0], items[1], items[2])
    out = replay_folder(args)
    check_out(out, args.replace)           # refused before anything is written
    stage = _replay_stage(out)
    if stage.exists():
        shutil.rmtree(stage)
    name = str(rec.get("name") or "run")
    try:
        spec = load_run(R.replay_files(rec, stage, ports=ports, where=f"bag {args.replay}"), name=name)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    return spec


def _replay_stage(out: Path) -> Path:
    return out.resolve().parent / f".{out.name}.replay-{os.getpid()}"


REPLAY_DIR = "replay"


def _replay_moved(spec: RunSpec, out: Path) -> RunSpec:
    """A replay that has run: its files from the staging folder into ``out/replay/``, the spec naming them there."""
    stage, dest = _replay_stage(out), out / REPLAY_DIR
    shutil.move(str(stage), dest)

    def moved(p: str | None) -> str | None:
        return None if p is None else str(dest / Path(p).relative_to(stage)) if Path(p).is_relative_to(stage) else p
    return dataclasses.replace(spec, source=str(moved(spec.source)), params=moved(spec.params),
                               controller_file=moved(spec.controller_file))


def out_folder(spec: RunSpec, args: Namespace, several: bool) -> Path:
    if getattr(args, "replay", None):
        return replay_folder(args)
    if args.out:
        return Path(args.out) / spec.name if several else Path(args.out)
    return spec.out


def offline(spec: RunSpec, out: Path) -> str:
    """bode.png/svg/csv/json and report.md from the run's bag (torsion bode's), and its summary line."""
    from torsion.cli import bode as B
    law = None
    if spec.controller_file is not None:
        law = str(out / "controller.yaml") if spec.controller_file_changed else spec.controller_file
    from torsion.runs.execute import EMULATED_PARAMS
    emulated = out / EMULATED_PARAMS        # the emulator's set with the run file's drive pole
    model = str(emulated) if spec.plant_kind == "emulator" and emulated.is_file() else spec.params
    res = B.analyse(str(out), model_name=model, online=str(out / "analyzer.json"), law=law)
    files = B.write_outputs(res, out, spec.title)
    (out / "report.md").write_text(B.summary_markdown(res, spec.title, str(out)) + run_markdown(spec, out))
    lines = [B.headline(res)] + [f"wrote {f}" for f in [*files, out / "report.md"]]
    return "\n".join(lines)


def run_markdown(spec: RunSpec, out: Path) -> str:
    import json
    info = json.loads((out / "run.json").read_text()) if (out / "run.json").is_file() else {}
    ctl = (f"`{spec.controller_node}` from `{spec.controller_file}`" if spec.controller_node else "none (open loop)")
    return ("\n## Run\n\n"
            f"Run file `{spec.source}`; plant {spec.plant_kind} (`{spec.params}`, {spec.input} input, period "
            f"{spec.period_s:g} s); controller {ctl}; nodes {info.get('how', '')}, ROS_DOMAIN_ID "
            f"{info.get('ros_domain_id', '')}, swept in {info.get('wall_s', float('nan')):.1f} s wall. "
            "Every node's parameters: `params.yaml`; the run's recipe (in the bag too): `recipe.json`."
            + (f" A replay of the bag `{info['replay_of']}` (its recipe's files: `{REPLAY_DIR}/`)."
               if info.get("replay_of") else "") + "\n")


def run_one(spec: RunSpec, out: Path, args: Namespace, say: Any = print) -> int:
    """One run in this process: its nodes, then the offline results."""
    import json

    from torsion.bench._proc import claim_domain, domain_lock_fd
    from torsion.runs.execute import check_out
    from torsion.runs.execute import run as execute
    check_out(out, args.replace)
    domain = claim_domain(101, 200, honour_env=True, seed=os.getpid())
    fd = domain_lock_fd(domain)
    how = "separate processes" if args.separate else "composed (one torsion_ros container)"
    say(f"[sweep] === {spec.name}: {spec.title or spec.source} ({how}, ROS_DOMAIN_ID {domain}, into {out})")
    try:
        r = execute(spec, out, separate=args.separate, env={"ROS_DOMAIN_ID": str(domain)},
                    say=lambda s: say("  " + s), pass_fds=() if fd is None else (fd,))
    except BaseException:
        if getattr(args, "replay", None):
            shutil.rmtree(_replay_stage(out), ignore_errors=True)   # the bag still holds the recipe
        raise
    replay = getattr(args, "replay", None)
    if replay:
        spec = _replay_moved(spec, out)
    (out / "run.json").write_text(json.dumps({"run_file": spec.source, "ros_domain_id": domain, "how": how,
                                              "wall_s": r["wall_s"], "exit_code": r["exit_code"],
                                              **({"replay_of": str(Path(replay).resolve())} if replay else {})},
                                             indent=1))
    say(f"[sweep] {spec.name}: swept in {r['wall_s']:.0f} s; recomputing offline from the bag")
    for line in offline(spec, out).splitlines():
        say("  " + line)
    return 0 if r["exit_code"] == 0 else 3


#: the parallel runs' processes while they run (a stop of this command stops them: SIGTERM, each its parts)
_CHILDREN: list[subprocess.Popen[str]] = []


def _child(spec: RunSpec, out: Path, args: Namespace, lock: threading.Lock, codes: dict[str, int]) -> None:
    """One run as a process of its own (``torsion sweep FILE --out DIR``) on a domain claimed for it."""
    from torsion.bench._proc import claim_domain, domain_lock_fd
    domain = claim_domain(101, 200, honour_env=False, seed=os.getpid() + len(codes) * 7919, set_env=False)
    fd = domain_lock_fd(domain)
    cmd = [sys.executable, "-c", "import sys; from torsion.cli import main; sys.exit(main())", "sweep",
           spec.source, "--out", str(out)] + [f for f, on in (("--separate", args.separate),
                                                               ("--replace", args.replace),
                                                               ("--quick", args.quick)) if on]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
                         env={**os.environ, "ROS_DOMAIN_ID": str(domain)}, pass_fds=() if fd is None else (fd,),
                         errors="replace")
    _CHILDREN.append(p)
    assert p.stdout is not None
    for line in p.stdout:
        with lock:
            print(f"[{spec.name}] {line}", end="", flush=True)
    codes[spec.name] = p.wait()


#: CPU seconds of one composed lockstep step, roughly (README: 10-17 k steps/s): only to order the runs
LOCKSTEP_STEP_S = 1e-4


def expected_s(spec: Any) -> float:
    """A run's planned length, for the order of parallel runs only: a lockstep (sim) run its planned
    steps x LOCKSTEP_STEP_S, a realtime one (emulator, rig) its planned seconds; 0 when the plan is
    not known ahead (a chirp; the analyzer then says what it takes)."""
    from torsion.runs.recipe import analyzer_parameters, plan_of
    try:
        plan = plan_of(analyzer_parameters({**spec.sweep, "control_period_s": spec.period_s}))
    except (ValueError, KeyError, TypeError):
        return 0.0
    if "duration_s" not in plan:
        return 0.0
    steps = plan["duration_s"] / plan["dt_s"]
    return float(steps * LOCKSTEP_STEP_S if spec.plant_kind == "sim" else plan["duration_s"])


def run(args: Namespace) -> int:
    runs = specs(args)
    several = len(runs) > 1
    outs = [out_folder(s, args, several) for s in runs]
    jobs = args.jobs or len(os.sched_getaffinity(0))
    if jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    from torsion.runs.execute import RunError
    t0 = time.monotonic()
    if not several or jobs == 1:
        failed = 0
        for s, o in zip(runs, outs):
            try:
                failed |= run_one(s, o, args) != 0
            except RunError as err:
                if not several:
                    raise
                print(f"torsion sweep: error: {err}", file=sys.stderr)
                failed = 1
        code = 1 if failed else 0
    else:
        from torsion.runs.execute import check_out
        if not args.replace:
            for o in outs:             # refuse before anything starts
                check_out(o, False)
        lock = threading.Lock()
        codes: dict[str, int] = {}
        pending = sorted(zip(runs, outs), key=lambda so: -expected_s(so[0]))     # longest first (stable)
        threads: list[threading.Thread] = []
        print(f"[sweep] {len(runs)} runs, {min(jobs, len(runs))} at a time, each on a ROS domain of its own")
        try:
            while pending or threads:
                threads = [t for t in threads if t.is_alive()]
                while pending and len(threads) < jobs:
                    s, o = pending.pop(0)
                    t = threading.Thread(target=_child, args=(s, o, args, lock, codes), daemon=True)
                    t.start()
                    threads.append(t)
                time.sleep(0.2)
        except KeyboardInterrupt:        # stopped: each run stops its own parts (torsion.cli.main: SIGTERM)
            for p in _CHILDREN:
                if p.poll() is None:
                    p.terminate()
            for p in _CHILDREN:
                try:
                    p.wait(30)
                except subprocess.TimeoutExpired:
                    p.kill()
            raise
        bad = {n: c for n, c in codes.items() if c}
        for n, c in bad.items():
            print(f"[sweep] {n} FAILED (exit {c})", file=sys.stderr)
        code = 1 if bad else 0
    print(f"[sweep] done in {time.monotonic() - t0:.0f} s: " + ", ".join(str(o) for o in outs))
    return code
