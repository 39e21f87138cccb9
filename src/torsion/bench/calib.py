"""``torsion bench calib``: the machine's scale for the benchmarks' timings.

A small fixed workload shaped like the bench's per-sample work (a law's method call on two
floats taken from a 4-vector, a 4x4 state update, a small dict), best of 5 repeats, divided by
its time on the machine the issues' absolute floors were measured on. > 1: a slower machine (or
a loaded one: the figure is measured at the load of the run it goes with); multiply time floors
by it, divide rate floors by it. Ratios measured within one run need no scale.
"""
from __future__ import annotations

import argparse
import os
import timeit
from typing import Any

#: us per iteration of the workload on the reference machine (the issues' calibration workload and
#: figure; back-to-back runs of both on the 2-core bench machine agree within a few %)
REFERENCE_US = 2.15

_SETUP = """
import numpy as np
A = np.eye(4) * 0.999
B = np.ones(4) * 1e-3
x = np.zeros(4)
class Law:
    def __init__(self):
        self.k, self.i = 0.3, 0.0
    def step(self, th, om):
        self.i += th * 1e-3
        return -self.k * th - 0.01 * om - 0.1 * self.i
law = Law()
"""
_BODY = """
u = law.step(float(x[0]), float(x[1]))
x = A @ x + B * u
d = {"s": u, "th": float(x[0])}
"""


def workload_us(number: int = 20000, repeat: int = 5) -> float:
    """Best-of-``repeat`` time of one workload iteration, us."""
    return min(timeit.repeat(_BODY, setup=_SETUP, number=number, repeat=repeat)) / number * 1e6


def machine_scale(number: int = 20000, repeat: int = 5) -> float:
    """The workload's time over the reference machine's (module docstring)."""
    return workload_us(number, repeat) / REFERENCE_US


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repeat", type=int, default=5, help="best of this many repeats (default 5)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    us = workload_us(repeat=max(1, args.repeat))
    return {"calib_scale": us / REFERENCE_US, "workload_us": us, "reference_us": REFERENCE_US,
            "load": os.getloadavg()[0]}
