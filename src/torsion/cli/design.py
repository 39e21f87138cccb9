"""``torsion design modal``: Whalley & Ebrahimi output-feedback gains for an m-inertia chain.

    torsion design modal --params whalley2000 --gamma -1,-3 --decay 0.5 --json

gamma_j = -w_n,j^2 (1/s^2), one per inertia; --frequencies-rad-s w1,..,wm is
the same as --gamma -w1^2,..,-wm^2. --decay is D = nu w_n (1/s): every mode's
envelope is exp(-D t), i.e. c_k / J_k = 2 D.

JSON keys (``--json``):
  params, units, gamma, decay_1_s
  H                         measurement vector, T = input_gain (r - H th) - drive_damping th_1'
  input_gain                k_bar = J_1, torque units per rad
  damping                   total damping to ground each inertia needs (2 D J_k), torque s/rad
  drive_damping             what the drive adds on inertia 1 (damping[0] minus the plant's own)
  damping_deficit           needed minus present on inertias 2..m (must be physical: brakes/tachos)
  target_eigenvalues        roots of s^2 + 2 D s - gamma_j, [re, im] 1/s
  closed_loop_eigenvalues   eigenvalues of the plant's closed-loop matrix under the law, [re, im] 1/s
  damped_frequencies_rad_s  distinct |imag| of closed_loop_eigenvalues
"""
from __future__ import annotations

import re

import numpy as np

from torsion import params as params_mod
from torsion.cli._common import complex_pairs, dump_json
from torsion.errors import LawError
from torsion.laws.modal import design_modal


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise LawError(f"expected a comma-separated list of numbers, got {text!r}") from None


def add_parser(sub) -> None:
    p = sub.add_parser("design", help="controller design (modal output feedback)")
    dsub = p.add_subparsers(dest="design", metavar="LAW")
    dsub.required = True
    m = dsub.add_parser("modal", help="Whalley & Ebrahimi Eq. 6.4 gains for target natural frequencies and decay")
    m._negative_number_matcher = re.compile(r"^-[\d.eE+,\s-]+$")  # so that --gamma -1,-3 parses
    m.add_argument("--params", default="whalley2000", help="built-in name or YAML file (default whalley2000)")
    g = m.add_mutually_exclusive_group(required=True)
    g.add_argument("--gamma", help="g1,..,gm: gamma_j = -w_n^2, negative, distinct (1/s^2)")
    g.add_argument("--frequencies-rad-s", help="w1,..,wm natural frequencies, rad/s (gamma = -w^2)")
    m.add_argument("--decay", type=float, required=True, help="decay rate D = nu w_n, 1/s")
    m.add_argument("--json", action="store_true", help="print JSON (keys in the module docstring)")
    m.set_defaults(func=run)


def design(params_spec: str, gamma: list[float], decay_1_s: float) -> dict:
    p = params_mod.load(params_spec)
    d = design_modal(p, gamma, decay_1_s)
    ev = d.closed_loop_eigenvalues
    return {
        "params": p.name, "units": p.units, "gamma": d.gamma, "decay_1_s": d.decay_1_s,
        "H": d.H, "input_gain": d.input_gain, "damping": d.damping, "drive_damping": d.drive_damping,
        "damping_deficit": d.damping_deficit,
        "target_eigenvalues": complex_pairs(d.target_eigenvalues),
        "closed_loop_eigenvalues": complex_pairs(ev),
        "damped_frequencies_rad_s": sorted({round(float(abs(z.imag)), 12) for z in ev if abs(z.imag) > 0}),
    }


def run(args) -> int:
    gamma = _floats(args.gamma) if args.gamma else [-(w ** 2) for w in _floats(args.frequencies_rad_s)]
    res = design(args.params, gamma, args.decay)
    if args.json:
        print(dump_json(res))
        return 0
    fmt = lambda v: ", ".join(f"{x:.6g}" for x in np.atleast_1d(v))  # noqa: E731
    print(f"modal design for {res['params']} ({res['units']}), gamma [{fmt(res['gamma'])}], decay {res['decay_1_s']:g} 1/s")
    print(f"  H = [{fmt(res['H'])}]   input gain {res['input_gain']:.6g}   drive damping {res['drive_damping']:.6g}")
    print(f"  damping needed [{fmt(res['damping'])}], deficit on inertias 2..m [{fmt(res['damping_deficit'])}]")
    print("  closed-loop eigenvalues: " + ", ".join(f"{r:.6g}{i:+.6g}j" for r, i in res["closed_loop_eigenvalues"]))
    return 0
