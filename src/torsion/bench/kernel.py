"""``torsion bench kernel``: samples/s of the compiled sample loop against the sample-by-sample path.

For p (at 1e-3 s), re_digital with its observer (1e-4 s) and smc (1e-4 s), as
torsion_control/config/{p,re_digital,smc}.yaml configure them on lofaro2008 (re_digital's
observer forced on), a closed-loop stepped-sine point (injection reference, settling then
4 measured periods, no adaptive settling) is swept by ``torsion.fr.simulate.simulate_sweep``
compiled (a long point: ``--kernel-samples``) and with ``compiled=False`` (the same law
function and plant step in the interpreter, sample by sample, as the nodes run them: a short
point, ``--reference-samples``). Each figure is the median of ``--repeats`` runs measured in
this one run, interleaved; the ratio is kernel / reference samples per wall second
(``_ratio_cpu``: per CPU second of this process, less sensitive to a loaded machine).

Also: the cold compile time (a fresh process with an empty numba cache: import, compile and
run one short sweep of each law kind), the warm start (the same again, cache filled), and a
machine calibration of this benchmark's own: the wall time of a fixed workload shaped like the
interpreter's per-sample work (a 4 x 4 numpy state update, float conversions, a method call,
a small dict), in microseconds per iteration, median of 5, so a reader can compare machines.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

PERIODS_S = {"p": 1e-3, "re_digital": 1e-4, "smc": 1e-4}
INPUT = {"p": "torque", "re_digital": "voltage", "smc": "torque"}
W_RAD_S = 150.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--kernel-samples", type=int, default=400_000, help="samples of the compiled point (default 4e5)")
    p.add_argument("--reference-samples", type=int, default=8_000, help="samples of the interpreted point (8000)")
    p.add_argument("--repeats", type=int, default=3, help="runs per figure, the median is reported (default 3)")
    p.add_argument("--no-cold", action="store_true", help="skip the cold-compile measurement (two subprocesses)")


class _Probe:
    def __init__(self) -> None:
        self.calls = 0

    def seen(self, value: float) -> float:
        self.calls += 1
        return value


def calibration_us(iterations: int = 20_000, repeats: int = 5) -> float:
    """Wall microseconds per iteration of a fixed workload shaped like the interpreter's per-sample
    work (median of ``repeats``)."""
    import numpy as np
    A = np.array([[1.0, 1e-3, 0.0, 0.0], [-0.2, 0.999, 0.1, 0.0], [0.0, 0.0, 1.0, 1e-3], [0.1, 0.0, -0.3, 0.998]])
    B = np.array([0.0, 1e-3, 0.0, 2e-3])
    probe = _Probe()
    out = []
    for _ in range(repeats):
        x = np.zeros(4)
        t = time.perf_counter()
        for k in range(iterations):
            u = probe.seen(0.5 - 0.3 * float(x[0]) - 0.01 * float(x[1]))
            x = A @ x + B * u
            d = {"k": k, "u": u, "y": float(x[0])}
            if d["y"] != d["y"]:
                break
        out.append((time.perf_counter() - t) / iterations * 1e6)
    return float(statistics.median(out))


def _law(name: str) -> Any:
    from pathlib import Path

    from torsion.laws.config import build_law, read_node_yaml
    cfg = read_node_yaml(Path(__file__).resolve().parents[3] / "torsion_control" / "config" / f"{name}.yaml") \
        if (Path(__file__).resolve().parents[3] / "torsion_control").is_dir() else {"law": name}
    if name == "re_digital":
        cfg["observer"] = "on"
    return build_law(cfg, name)


def _plan(dt: float, samples: int) -> Any:
    import math

    from torsion.fr import SweepPlan
    per = 2 * math.pi / W_RAD_S
    settle = max(dt, samples * dt - 4 * per)
    return SweepPlan(dt_s=dt, frequencies_rad_s=(W_RAD_S,), amplitude=0.01, injection="reference", refine=False,
                     settle_s=settle, settle_periods=0.0, measure_periods=4, settle_tol=0.0, max_settle_s=settle,
                     output_limit=100.0)


def _loop(name: str) -> tuple[Any, Any]:
    """(model, law) of one benchmark loop (the law's design at its period done before timing)."""
    from torsion.model import ChainModel
    from torsion.params import load
    law = _law(name)
    law.kernel(PERIODS_S[name])
    return ChainModel(load("lofaro2008"), INPUT[name]), law


def _samples_per_s(name: str, samples: int, compiled: bool,
                   loop: tuple[Any, Any] | None = None) -> tuple[float, float]:
    """Samples per wall second and per CPU second of this process, of one point of ``samples``
    samples (the sweep alone is timed)."""
    from torsion.fr.simulate import simulate_sweep
    model, law = loop or _loop(name)
    plan = _plan(PERIODS_S[name], samples)
    t, c = time.perf_counter(), time.process_time()
    res, _ = simulate_sweep(model, plan, controller=law, compiled=compiled)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    if res is None or res.status != "complete":
        raise RuntimeError(f"bench kernel: the {name} point did not complete: {res.reason if res else None}")
    n = res.points[0].spec.total_samples
    return n / wall, n / max(cpu, 1e-9)


_COLD = """
import time
t = time.perf_counter()
from torsion.bench.kernel import _samples_per_s
for name in ("p", "re_digital", "smc"):
    _samples_per_s(name, 2000, True)
print(time.perf_counter() - t)
"""


def _cold(cache: str) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "TORSION_NUMBA": "1"}
    out = subprocess.run([sys.executable, "-c", _COLD], capture_output=True, text=True, env=env, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def run(args: argparse.Namespace) -> dict[str, Any]:
    from torsion.kernel.jit import enabled
    if not enabled():
        raise RuntimeError("bench kernel: TORSION_NUMBA=0 (compilation off): nothing to compare")
    res: dict[str, Any] = {"load_1min": os.getloadavg()[0], "calibration_us": calibration_us()}
    if not args.no_cold:
        with tempfile.TemporaryDirectory() as tmp:
            res["cold_start_s"] = _cold(tmp)          # compile every kernel, then the three short sweeps
            res["warm_start_s"] = _cold(tmp)          # the same from the disk cache
    for name in PERIODS_S:
        loop = _loop(name)
        _samples_per_s(name, 2000, True, loop)          # compiled (or loaded) and warm before timing
        ker, ref = [], []
        for _ in range(args.repeats):
            ker.append(_samples_per_s(name, args.kernel_samples, True, loop))
            ref.append(_samples_per_s(name, args.reference_samples, False, loop))
        k, r = statistics.median(x[0] for x in ker), statistics.median(x[0] for x in ref)
        kc, rc = statistics.median(x[1] for x in ker), statistics.median(x[1] for x in ref)
        res.update({f"{name}_dt_s": PERIODS_S[name], f"{name}_kernel_samples_per_s": k,
                    f"{name}_reference_samples_per_s": r, f"{name}_ratio": k / r,
                    f"{name}_ratio_cpu": kc / rc})
    res["load_1min_end"] = os.getloadavg()[0]
    return res
