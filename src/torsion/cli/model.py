"""``torsion model``: transfer function, poles, zeros and resonance figures of a drive.

JSON keys (``--json``):
  params, units, input, output          what was modelled
  num, den                              TF coefficients, descending powers of s, den monic
  poles, zeros                          lists of [re, im], 1/s
  modal_frequencies_rad_s               undamped natural frequencies (0 = rigid-body mode)
  delay_s                               the set's pure input delay, s (e^{-s delay_s}, not in num/den)
  m = 2 only: w_ar_rad_s, w_r_rad_s     anti-resonance and resonance, rad/s (docs/model.md)
              peak_db, dip_db            local max/min of |y/u| near w_r and w_ar, dB
              peak_to_dip_db, gain_separation_db (40 log10(w_r/w_ar)), dB
"""
from __future__ import annotations

from argparse import Namespace
from typing import Any

import numpy as np

from torsion import params as params_mod
from torsion.cli._common import Subparsers, complex_pairs, dump_json
from torsion.model import INPUTS, ChainModel


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser("model", help="transfer function, poles, zeros, w_ar, w_r of a parameter set")
    p.add_argument("--params", default="lofaro2008", help="built-in name or YAML file (default lofaro2008)")
    p.add_argument("--input", choices=INPUTS, default="torque", help="plant input (voltage/duty need a motor)")
    p.add_argument("--output", default="0", help="output: inertia index N (its position) or a name like velocity[0]")
    p.add_argument("--json", action="store_true", help="print JSON (keys in the module docstring)")
    p.set_defaults(func=run)


def describe(params_spec: str, input: str = "torque", output: str | int = 0) -> dict[str, Any]:
    p = params_mod.load(params_spec)
    mdl = ChainModel(p, input)
    out = int(output) if str(output).isdigit() else output
    tf = mdl.tf(out)
    num, den = np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)
    res = {
        "params": p.name, "units": p.units, "input": input, "output": mdl.output_names[mdl.output_index(out)],
        "num": num, "den": den,
        "poles": complex_pairs(np.roots(den)), "zeros": complex_pairs(np.roots(num)) if num.size > 1 else [],
        "modal_frequencies_rad_s": mdl.modal_frequencies_rad_s(), "delay_s": mdl.delay_s,
    }
    if p.m == 2:
        res.update({"w_ar_rad_s": mdl.w_ar_rad_s, "w_r_rad_s": mdl.w_r_rad_s,
                    "gain_separation_db": mdl.gain_separation_db})
        pd = mdl.peak_dip(out)
        res.update({k: pd[k] for k in ("peak_db", "dip_db", "peak_to_dip_db")})
    return res


def run(args: Namespace) -> int:
    res = describe(args.params, args.input, args.output)
    if args.json:
        print(dump_json(res))
        return 0
    def fmt(c: list[float]) -> str:
        return " ".join(f"{v:.6g}" for v in c)
    print(f"{res['params']} ({res['units']}), {res['output']} / {res['input']}")
    print(f"  num: {fmt(res['num'])}\n  den: {fmt(res['den'])}")
    print("  poles: " + ", ".join(f"{r:.6g}{i:+.6g}j" for r, i in res["poles"]))
    print("  zeros: " + ", ".join(f"{r:.6g}{i:+.6g}j" for r, i in res["zeros"]))
    print("  modal frequencies: " + ", ".join(f"{w:.6g}" for w in res["modal_frequencies_rad_s"]) + " rad/s")
    if res["delay_s"]:
        print(f"  input delay {res['delay_s'] * 1e3:.4g} ms (times e^(-s delay), not in num/den)")
    if "w_r_rad_s" in res:
        print(f"  w_ar {res['w_ar_rad_s']:.4f} rad/s, w_r {res['w_r_rad_s']:.4f} rad/s, "
              f"gain separation {res['gain_separation_db']:.2f} dB")
        print(f"  peak {res['peak_db']:.2f} dB, dip {res['dip_db']:.2f} dB, peak-to-dip {res['peak_to_dip_db']:.2f} dB")
    return 0
