"""``torsion bench lockstep``: plant node + trivial feedback node in lockstep, two processes or composed.

Prints steps per second of the closed lockstep loop (one State out, one
Command back, one exact ZOH step per round trip), and in the same run the
round-trip rate of a naive rclpy ping-pong (std_msgs/Float64, rclpy.spin,
two processes) as the baseline, and their ratio. Variants (``--variants``)
show what limits the rate: the loop with plant and controller pinned to
separate CPUs (``pinned``), the same loop on the plain rclpy executor
(``executor_loop``), the transport's floor (``hot_pingpong``: Float64 ping-pong
through the same hot loop), and the plant without /clock and JointState.
``--controller LAW``: one law's controller node instead of the trivial one, at
the law's loop period (``LOOPS``; plant + controller + a step reference), against
the trivial loop in the same run (``torsion bench controllers`` does every law).

``--composed``: the same nodes in one process (``torsion_ros`` container, one hot
loop, messages handed over in memory: ``torsion_ros.intra``), ``--repeat`` (3) interleaved
repetitions of (two processes, composed, composed with the recorder node in the
container recording state and command, and both of these again with
``use_intra_process_comms:=false``: the nodes' messages through DDS, as before);
each figure is the median with its min and max: ``two_process_steps_per_s``,
``composed_steps_per_s``, ``composed_ratio`` (per-repetition composed / two-process),
``intra_ratio`` and ``recorder_intra_ratio`` (per repetition, composed / the same run without
intra-process delivery, by rate; ``*_cpu_ratio``: by loop CPU per step),
``composed_no_intra_steps_per_s``, ``composed_with_recorder_no_intra_steps_per_s``,
``composed_with_recorder_steps_per_s``,
``composed_cpu_us_per_step`` and ``composed_with_recorder_cpu_us_per_step`` (the container's
loop-thread CPU per step: the cost on an idle core, less sensitive to load than the rates),
``recorded_states`` (fewest States in a recorder bag; ``recorded_contiguous``: every
bag holds sample indices 0..steps-1) against ``steps``; the container's memory
(``container_rss_growth_mib``: RSS after the run minus before, after a full garbage
collection; ``container_objects_growth``: tracked Python objects, the same way; the
largest over the composed runs) and its garbage collections (``gc_max_pause_ms``).
``--leak-steps N`` adds one composed run of N steps with the same memory figures (a
long run: what grows with the steps would show there). Beside the figures: ``calib_scale``
(``torsion.bench.calib``: > 1 on a slower or loaded machine) and the 1-minute load average
before and after (``load_start``, ``load_end``); the absolute floors are the reference
machine's, the in-run ratios count where they disagree. With ``--controller LAW`` it
gives the law's ``realtime_factor`` composed (steps/s x period; floor 1.0 for SMC at
1e-4 s) and ``two_process_realtime_factor``.
"""
from __future__ import annotations

import argparse
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from torsion.bench._proc import Proc, median_min_max, read_figures

#: law -> (period s, plant input, parameter set)
LOOPS = {
    "p": (1e-3, "torque", "lofaro2008"),
    "notch": (1e-3, "torque", "lofaro2008"),
    "lowpass": (1e-3, "torque", "lofaro2008"),
    "re": (2e-6, "voltage", "lofaro2008"),
    "smc": (1e-4, "torque", "lofaro2008"),
    "modal": (1e-2, "torque", "whalley2000"),
}

VARIANTS = {
    # name: plant params (trivial controller gets executor too)
    "default": {},
    "joint_states_every_sample": {"joint_states_every": 1},
    "no_joint_states_clock": {"joint_states_every": 0, "publish_clock": False},
}

#: issue floors on this 2-core machine, idle
COMPOSED_FLOOR_STEPS_PER_S = 10000.0
COMPOSED_RATIO_FLOOR = 3.0
RECORDER_FLOOR_STEPS_PER_S = 8000.0
#: intra-process delivery (torsion_ros.intra): composed / the same run over DDS, and the loop's CPU per
#: step on the reference machine (calib_scale 1)
INTRA_RATIO_FLOOR = 3.0
RECORDER_INTRA_RATIO_FLOOR = 2.5
CPU_US_PER_STEP_FLOOR = 27.0
TRIVIAL_GAINS = {"kp": 1.0, "kd": 0.01}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=int, default=10000, help="lockstep samples per run (default 10000)")
    p.add_argument("--baseline-count", type=int, default=5000, help="ping-pong round trips (default 5000)")
    p.add_argument("--pin", action="store_true",
                   help="pin the plant to CPU 0 and the controller to CPU 1 (when 2+ CPUs)")
    p.add_argument("--controller", default="", help="measure this law's controller node instead of the trivial "
                   "one (p, notch, lowpass, re, smc, modal; at its loop period, see `torsion bench controllers`)")
    p.add_argument("--variants", action="store_true", help="also run the variants that show what limits the rate")
    p.add_argument("--composed", action="store_true",
                   help="also in one process (torsion_ros container), with and without the recorder; medians")
    p.add_argument("--repeat", type=int, default=3, help="--composed: interleaved repetitions (default 3)")
    p.add_argument("--leak-steps", type=int, default=0,
                   help="--composed: one more composed run of this many steps, for its memory figures")


def lockstep_rate(steps: int, plant_params: dict[str, Any] | None = None, ctl_params: dict[str, Any] | None = None,
                  controller: tuple[str, str] = ("torsion_plant", "trivial_controller"), timeout: float = 300,
                  env: dict[str, Any] | None = None, pin: bool = False) -> float:
    pp = {"duration_s": steps * 1e-3, "control_period_s": 1e-3, **(plant_params or {})}
    if "control_period_s" in (plant_params or {}):
        pp["duration_s"] = steps * pp["control_period_s"]  # from plant_params (checked above)
    cp = {**TRIVIAL_GAINS, **(ctl_params or {})} if controller[1] == "trivial_controller" else ctl_params
    with tempfile.TemporaryDirectory(prefix="torsion-bench-") as tmp:
        pp["stats_file"] = f"{tmp}/plant.json"
        with Proc(*controller, params=cp, env=env, cpu=1 if pin else None), \
                Proc("torsion_plant", "plant", params=pp, env=env, cpu=0 if pin else None) as plant:
            plant.wait(timeout)
            return float(read_figures(pp["stats_file"], plant)["steps_per_s"])


def _config(law: str) -> str:
    from ament_index_python.packages import get_package_share_directory
    return f"{get_package_share_directory('torsion_control')}/config/{law}.yaml"


def _law_plant(law: str, steps: int) -> dict[str, Any]:
    dt, inp, params = LOOPS[law]
    return {"params": params, "input": inp, "control_period_s": dt, "duration_s": steps * dt}


#: the law runs' step reference (free-running, 10 Hz)
LAW_REFERENCE = {"lockstep": False, "kind": "step", "amplitude": 0.01, "rate_hz": 10.0}


def law_rate(law: str, steps: int, timeout: float = 600) -> float:
    with tempfile.TemporaryDirectory(prefix="torsion-bench-") as tmp:
        pp = {**_law_plant(law, steps), "stats_file": f"{tmp}/plant.json"}
        with Proc("torsion_control", "reference", params=LAW_REFERENCE), \
                Proc("torsion_control", f"{law}_controller", args=["--ros-args", "--params-file", _config(law)]), \
                Proc("torsion_plant", "plant", params=pp) as plant:
            plant.wait(timeout)
            return float(read_figures(pp["stats_file"], plant)["steps_per_s"])


def baseline_rate(count: int, timeout: float = 120, hot: bool = False) -> float:
    with tempfile.TemporaryDirectory(prefix="torsion-bench-") as tmp, \
            Proc("torsion_plant", "pingpong", params={"role": "pong", "hot": hot}), \
            Proc("torsion_plant", "pingpong", params={"role": "ping", "count": count, "hot": hot,
                                                      "stats_file": f"{tmp}/ping.json"}) as ping:
        ping.wait(timeout)
        return float(read_figures(f"{tmp}/ping.json", ping)["round_trips_per_s"])


def write_params(path: Path, sections: dict[str, dict[str, Any]]) -> Path:
    """A standard ROS 2 params file: one ``<node>: ros__parameters:`` section per node."""
    import yaml
    path.write_text(yaml.safe_dump({node: {"ros__parameters": p} for node, p in sections.items()},
                                   default_flow_style=False))
    return path


def composed_run(steps: int, *, recorder: bool = False, law: str = "", timeout: float = 600,
                 env: dict[str, Any] | None = None, intra: bool = True) -> dict[str, Any]:
    """One container run: [recorder] controller plant (a law: reference + its controller + plant);
    ``intra=False``: with ``use_intra_process_comms:=false`` (every message through DDS)."""
    with tempfile.TemporaryDirectory(prefix="torsion-bench-composed-") as tmp:
        bag = Path(tmp) / "bag"
        if law:
            sections = {"plant": _law_plant(law, steps), "reference": dict(LAW_REFERENCE)}
            nodes = ["reference", f"{law}_controller", "plant"]
            files = [_config(law)]
        else:
            sections = {"plant": {"duration_s": steps * 1e-3, "control_period_s": 1e-3},
                        "trivial_controller": dict(TRIVIAL_GAINS)}
            nodes = ["trivial_controller", "plant"]
            files = []
        sections["plant"]["stats_file"] = str(Path(tmp) / "plant.json")
        if recorder:
            sections["recorder"] = {"bag": str(bag), "topics": "state:torsion_msgs/msg/State,"
                                                               "command:torsion_msgs/msg/Command"}
            sections["plant"]["wait_for_subscribers"] = 2
            nodes.insert(0, "recorder")
        files.append(str(write_params(Path(tmp) / "params.yaml", sections)))
        ros = ["--ros-args"] + [x for f in files for x in ("--params-file", f)]
        if not intra:
            ros += ["-p", "use_intra_process_comms:=false"]
        stats = Path(tmp) / "container.json"
        with Proc("torsion_ros", "container", args=[*nodes, "--stats-file", str(stats), *ros], env=env) as c:
            code = c.wait(timeout)
            log = c.log()
        if code != 0:
            from torsion.errors import TorsionError
            raise TorsionError(f"container exited {code}:\n{log[-2000:]}")
        f = read_figures(stats, c)
        out = {"steps_per_s": float(read_figures(sections["plant"]["stats_file"], c)["steps_per_s"]),
               "rss_growth_mib": f["container_rss_end_mib"] - f["container_rss_start_mib"],
               "objects_growth": f["container_objects_end"] - f["container_objects_start"],
               "gc_max_pause_ms": f["container_gc_max_pause_ms"], "gc_collections": f["container_gc_collections"],
               # the loop thread's CPU per step: what the rate would be on an idle core, less the load's share
               "cpu_us_per_step": f["container_loop_cpu_s"] / steps * 1e6}
        if recorder:
            from torsion.bag import field_arrays
            k = field_arrays(bag, "/state", ["sample_index"])["sample_index"]
            out["recorded_states"] = int(k.size)
            out["recorded_contiguous"] = bool(k.size == steps and (k == range(steps)).all())
            out["recorded_commands"] = int(field_arrays(bag, "/command", ["state_index"])["state_index"].size)
        return out


def _mmm(out: dict[str, Any], key: str, values: Iterable[float]) -> float:
    med, lo, hi = median_min_max(values)
    out[key], out[f"{key}_min"], out[f"{key}_max"] = med, lo, hi
    return med


def run_composed(args: argparse.Namespace, out: dict[str, Any]) -> None:
    import os

    from torsion.bench.calib import machine_scale
    steps, law = args.steps, args.controller
    out["load_start"] = os.getloadavg()[0]
    out["calib_scale"] = machine_scale()
    two, comp, rec, ratios, runs = [], [], [], [], []
    plain, plain_rec = [], []
    for _ in range(max(1, args.repeat)):          # interleaved: drift of the machine's load hits all alike
        two.append(law_rate(law, steps) if law else lockstep_rate(steps))
        c = composed_run(steps, law=law)
        comp.append(c["steps_per_s"])
        ratios.append(c["steps_per_s"] / two[-1])
        runs.append(c)
        plain.append(composed_run(steps, law=law, intra=False))
        if not law:
            r = composed_run(steps, recorder=True)
            rec.append(r)
            runs.append(r)
            plain_rec.append(composed_run(steps, recorder=True, intra=False))
    out["repetitions"] = max(1, args.repeat)
    out["steps"] = steps
    _mmm(out, "two_process_steps_per_s", two)
    med = _mmm(out, "composed_steps_per_s", comp)
    _mmm(out, "composed_ratio", ratios)
    _mmm(out, "composed_cpu_us_per_step", [r["cpu_us_per_step"] for r in runs if "recorded_states" not in r])
    _mmm(out, "composed_no_intra_steps_per_s", [r["steps_per_s"] for r in plain])
    _mmm(out, "composed_no_intra_cpu_us_per_step", [r["cpu_us_per_step"] for r in plain])
    _mmm(out, "intra_ratio", [c / p["steps_per_s"] for c, p in zip(comp, plain)])
    _mmm(out, "intra_cpu_ratio", [p["cpu_us_per_step"] / c["cpu_us_per_step"]
                                  for c, p in zip([r for r in runs if "recorded_states" not in r], plain)])
    if law:
        dt = LOOPS[law][0]
        out["period_s"] = dt
        out["realtime_factor"] = med * dt
        out["realtime_factor_min"], out["realtime_factor_max"] = min(comp) * dt, max(comp) * dt
        out["two_process_realtime_factor"] = out["two_process_steps_per_s"] * dt
        out["meets_realtime_floor"] = bool(out["realtime_factor"] >= 1.0)
    else:
        rmed = _mmm(out, "composed_with_recorder_steps_per_s", [r["steps_per_s"] for r in rec])
        _mmm(out, "composed_with_recorder_cpu_us_per_step", [r["cpu_us_per_step"] for r in rec])
        _mmm(out, "composed_with_recorder_no_intra_steps_per_s", [r["steps_per_s"] for r in plain_rec])
        _mmm(out, "composed_with_recorder_no_intra_cpu_us_per_step", [r["cpu_us_per_step"] for r in plain_rec])
        _mmm(out, "recorder_intra_ratio", [r["steps_per_s"] / p["steps_per_s"] for r, p in zip(rec, plain_rec)])
        _mmm(out, "recorder_intra_cpu_ratio", [p["cpu_us_per_step"] / r["cpu_us_per_step"]
                                               for r, p in zip(rec, plain_rec)])
        out["recorded_states"] = min(r["recorded_states"] for r in rec + plain_rec)
        out["recorded_commands"] = min(r["recorded_commands"] for r in rec + plain_rec)
        out["recorded_contiguous"] = all(r["recorded_contiguous"] for r in rec + plain_rec)
        out["composed_floor_steps_per_s"] = COMPOSED_FLOOR_STEPS_PER_S
        out["composed_ratio_floor"] = COMPOSED_RATIO_FLOOR
        out["recorder_floor_steps_per_s"] = RECORDER_FLOOR_STEPS_PER_S
        out["intra_ratio_floor"] = INTRA_RATIO_FLOOR
        out["recorder_intra_ratio_floor"] = RECORDER_INTRA_RATIO_FLOOR
        out["cpu_us_per_step_floor"] = CPU_US_PER_STEP_FLOOR
        out["cpu_us_per_step_floor_here"] = CPU_US_PER_STEP_FLOOR * out["calib_scale"]
        every = out["recorded_states"] == steps and out["recorded_commands"] == steps and out["recorded_contiguous"]
        out["meets_floors"] = bool(med >= COMPOSED_FLOOR_STEPS_PER_S and out["composed_ratio"] >= COMPOSED_RATIO_FLOOR
                                   and rmed >= RECORDER_FLOOR_STEPS_PER_S and every)
        out["meets_intra_floors"] = bool(out["intra_ratio"] >= INTRA_RATIO_FLOOR
                                         and out["recorder_intra_ratio"] >= RECORDER_INTRA_RATIO_FLOOR and every
                                         and out["composed_cpu_us_per_step"] <= out["cpu_us_per_step_floor_here"])
    out["container_rss_growth_mib"] = max(r["rss_growth_mib"] for r in runs)
    out["container_objects_growth"] = max(r["objects_growth"] for r in runs)
    out["gc_max_pause_ms"] = max(r["gc_max_pause_ms"] for r in runs)
    if args.leak_steps:
        r = composed_run(args.leak_steps, recorder=not law, law=law, timeout=max(600.0, args.leak_steps / 500.0))
        out.update({"leak_steps": args.leak_steps, "leak_steps_per_s": r["steps_per_s"],
                    "leak_rss_growth_mib": r["rss_growth_mib"], "leak_objects_growth": r["objects_growth"],
                    "leak_gc_collections": r["gc_collections"], "leak_gc_max_pause_ms": r["gc_max_pause_ms"]})
        if "recorded_states" in r:
            out["leak_recorded_states"] = r["recorded_states"]
    out["load_end"] = os.getloadavg()[0]


def run(args: argparse.Namespace) -> dict[str, Any]:
    if args.controller:
        if args.controller not in LOOPS:
            from torsion.errors import TorsionError
            raise TorsionError(f"unknown controller {args.controller!r}; known: {sorted(LOOPS)}")
        out = {"controller": args.controller, "steps": args.steps, "period_s": LOOPS[args.controller][0]}
        if args.composed:
            run_composed(args, out)
            return out
        trivial = lockstep_rate(args.steps)
        rate = law_rate(args.controller, args.steps)
        dt = LOOPS[args.controller][0]
        out.update({"steps_per_s": rate, "realtime_factor": rate * dt, "trivial_steps_per_s": trivial,
                    "ratio": rate / trivial})
        return out
    base = baseline_rate(args.baseline_count)
    rate = lockstep_rate(args.steps, pin=args.pin)
    out = {"steps": args.steps, "steps_per_s": rate, "baseline_steps_per_s": base, "ratio": rate / base,
           "cpu_pinned": args.pin, "floor_steps_per_s": 3000.0, "goal_steps_per_s": 10000.0}
    if args.variants:
        out["pinned_steps_per_s"] = lockstep_rate(args.steps, pin=True)
        out["hot_pingpong_round_trips_per_s"] = baseline_rate(args.baseline_count, hot=True)
        out["executor_loop_steps_per_s"] = lockstep_rate(args.steps, env={"TORSION_HOT_LOOP": "0"})
        for name, pp in VARIANTS.items():
            if name != "default":
                out[f"{name}_steps_per_s"] = lockstep_rate(args.steps, pp)
    if args.composed:
        run_composed(args, out)
    return out
