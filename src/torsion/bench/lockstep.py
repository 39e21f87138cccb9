"""``torsion bench lockstep``: plant node + trivial feedback node, two processes, lockstep.

Prints steps per second of the closed lockstep loop (one State out, one
Command back, one exact ZOH step per round trip), and in the same run the
round-trip rate of a naive rclpy ping-pong (std_msgs/Float64, rclpy.spin,
two processes) as the baseline, and their ratio. Variants (``--variants``)
show what limits the rate: the loop with plant and controller pinned to
separate CPUs (``pinned``), the same loop on the plain rclpy executor
(``executor_loop``), the transport's floor (``hot_pingpong``: Float64 ping-pong
through the same hot wait-set loop), and the plant without /clock and JointState.
``--controller LAW``: one law's controller node instead of the trivial one, at
the law's loop period (``LOOPS``; plant + controller + a step reference), against
the trivial loop in the same run (``torsion bench controllers`` does every law).
"""
from __future__ import annotations

from torsion.bench._proc import Proc, figure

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


def add_arguments(p) -> None:
    p.add_argument("--steps", type=int, default=10000, help="lockstep samples per run (default 10000)")
    p.add_argument("--baseline-count", type=int, default=5000, help="ping-pong round trips (default 5000)")
    p.add_argument("--pin", action="store_true",
                   help="pin the plant to CPU 0 and the controller to CPU 1 (when 2+ CPUs)")
    p.add_argument("--controller", default="", help="measure this law's controller node instead of the trivial "
                   "one (p, notch, lowpass, re, smc, modal; at its loop period, see `torsion bench controllers`)")
    p.add_argument("--variants", action="store_true", help="also run the variants that show what limits the rate")


def lockstep_rate(steps: int, plant_params: dict | None = None, ctl_params: dict | None = None,
                  controller: tuple[str, str] = ("torsion_plant", "trivial_controller"), timeout: float = 300,
                  env: dict | None = None, pin: bool = False) -> float:
    pp = {"duration_s": steps * 1e-3, "control_period_s": 1e-3, **(plant_params or {})}
    if "control_period_s" in (plant_params or {}):
        pp["duration_s"] = steps * plant_params["control_period_s"]
    with Proc(*controller, params={"kp": 1.0, "kd": 0.01, **(ctl_params or {})} if controller[1] == "trivial_controller" else ctl_params, env=env,
              cpu=1 if pin else None) as ctl, \
            Proc("torsion_plant", "plant", params=pp, env=env, cpu=0 if pin else None) as plant:
        plant.wait(timeout)
        return figure(plant.log(), "steps_per_s")


def _config(law: str) -> str:
    from ament_index_python.packages import get_package_share_directory
    return f"{get_package_share_directory('torsion_control')}/config/{law}.yaml"


def law_rate(law: str, steps: int, timeout: float = 600) -> float:
    dt, inp, params = LOOPS[law]
    with Proc("torsion_control", "reference", params={"lockstep": False, "kind": "step", "amplitude": 0.01,
                                                     "rate_hz": 10.0}), \
            Proc("torsion_control", f"{law}_controller", args=["--ros-args", "--params-file", _config(law)]), \
            Proc("torsion_plant", "plant", params={"params": params, "input": inp, "control_period_s": dt,
                                                   "duration_s": steps * dt}) as plant:
        plant.wait(timeout)
        return figure(plant.log(), "steps_per_s")


def baseline_rate(count: int, timeout: float = 120, hot: bool = False) -> float:
    with Proc("torsion_plant", "pingpong", params={"role": "pong", "hot": hot}) as pong, \
            Proc("torsion_plant", "pingpong", params={"role": "ping", "count": count, "hot": hot}) as ping:
        ping.wait(timeout)
        return figure(ping.log(), "round_trips_per_s")


def run(args) -> dict:
    if args.controller:
        if args.controller not in LOOPS:
            from torsion.errors import TorsionError
            raise TorsionError(f"unknown controller {args.controller!r}; known: {sorted(LOOPS)}")
        trivial = lockstep_rate(args.steps)
        rate = law_rate(args.controller, args.steps)
        dt = LOOPS[args.controller][0]
        return {"controller": args.controller, "steps": args.steps, "period_s": dt, "steps_per_s": rate,
                "realtime_factor": rate * dt, "trivial_steps_per_s": trivial, "ratio": rate / trivial}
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
    return out
