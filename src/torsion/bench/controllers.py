"""``torsion bench controllers``: closed-loop lockstep rate of every controller node.

For each law: plant node + the law's controller node (its config/<law>.yaml) +
a free-running step reference, three processes, lockstep at the law's loop
period; steps per second of the closed loop (from the plant's log) and the
real-time factor at that period (simulated s per wall s = steps/s * period).
The foundation's trivial feedback node is measured in the same run, at 1 ms,
as the reference figure. Periods: p, notch, lowpass 1e-3 s; smc 1e-4 s (the
thesis' 10 kHz, the hard case: RTF >= 1 needs 10 000 steps/s); re 2e-6 s
(what its thesis gains need to be stable, see torsion.laws.re); modal 1e-2 s
on whalley2000. Unless ROS_DOMAIN_ID is set, a free domain is claimed
(``torsion.bench._proc.claim_domain``) so that other runs on the machine
cannot answer this run's states. The loop of one law (``LOOPS``, ``law_rate``)
is in :mod:`torsion.bench.lockstep`, where ``torsion bench lockstep
--controller LAW`` measures one law the same way.
"""
from __future__ import annotations

import argparse
import os
from typing import Any

from torsion.bench._proc import claim_domain
from torsion.bench.lockstep import LOOPS, law_rate, lockstep_rate


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=int, default=5000, help="lockstep samples per law (default 5000)")
    p.add_argument("--laws", default=",".join(LOOPS), help=f"comma-separated subset of {','.join(LOOPS)}")


def run(args: argparse.Namespace) -> dict[str, Any]:
    claim_domain()
    laws = [x for x in args.laws.split(",") if x]
    unknown = sorted(set(laws) - set(LOOPS))
    if unknown:
        from torsion.errors import TorsionError
        raise TorsionError(f"unknown law(s) {unknown}; known: {sorted(LOOPS)}")
    out: dict[str, Any] = {"steps": args.steps, "ros_domain_id": int(os.environ.get("ROS_DOMAIN_ID", "0"))}
    trivial = lockstep_rate(args.steps)
    out["trivial_steps_per_s"] = trivial
    out["trivial_realtime_factor_at_1ms"] = trivial * 1e-3
    for law in laws:
        rate = law_rate(law, args.steps)
        dt = LOOPS[law][0]
        out[f"{law}_period_s"] = dt
        out[f"{law}_steps_per_s"] = rate
        out[f"{law}_realtime_factor"] = rate * dt
        out[f"{law}_vs_trivial"] = rate / trivial
    return out
