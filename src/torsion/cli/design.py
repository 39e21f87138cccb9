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
  stability                 stable | marginal | unstable: the loop as built (the plant's own damping)
  placement_error_1_s       max distance of closed_loop_eigenvalues from target_eigenvalues, 1/s
  warning                   null, or why the loop as built is not the design (unstable, marginal, or the
                            eigenvalues moved): the method needs damping 2 D J_k to ground on inertias 2..m

The design holds only when inertias 2..m have that damping physically (brakes,
tachos: the parameter set's ``damping``); the drive torque can add it on
inertia 1 only. Without it the printed loop is what the plant would do, and the
command says so.
"""
from __future__ import annotations

import re
import sys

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
    scale = max(1.0, float(np.max(np.abs(ev))))
    worst = float(np.max(ev.real))
    stability = "unstable" if worst > 1e-9 * scale else ("marginal" if worst >= -1e-9 * scale else "stable")
    err = float(max(min(abs(e - t) for t in d.target_eigenvalues) for e in ev))
    return {
        "params": p.name, "units": p.units, "gamma": d.gamma, "decay_1_s": d.decay_1_s,
        "H": d.H, "input_gain": d.input_gain, "damping": d.damping, "drive_damping": d.drive_damping,
        "damping_deficit": d.damping_deficit,
        "target_eigenvalues": complex_pairs(d.target_eigenvalues),
        "closed_loop_eigenvalues": complex_pairs(ev),
        "damped_frequencies_rad_s": sorted({round(float(abs(z.imag)), 12) for z in ev if abs(z.imag) > 0}),
        "stability": stability, "placement_error_1_s": err,
        "warning": _warning(p, d, ev, stability, err),
    }


def _warning(p, d, ev, stability: str, err: float) -> str | None:
    """Why the loop as built is not the design, or None."""
    short = [(k + 2, float(v)) for k, v in enumerate(d.damping_deficit) if v > 1e-9 * max(1.0, d.damping[k + 1])]
    excess = [(k + 2, float(-v)) for k, v in enumerate(d.damping_deficit) if -v > 1e-9 * max(1.0, d.damping[k + 1])]
    unit = "N m s/rad" if p.units == "SI" else "oz-in-s/rad"
    which = "inertia 2" if p.m == 2 else f"every inertia 2..{p.m}"
    need = (f"the method needs damping to ground 2 D J_k on {which} (brakes, tachos: the parameter set's "
            f"damping; the drive can add it on inertia 1 only)")
    lack = ("; this plant lacks " + ", ".join(f"{v:.4g} {unit} on inertia {k}" for k, v in short)) if short else ""
    more = ("; this plant has more on " + ", ".join(f"inertia {k} (+{v:.4g} {unit})" for k, v in excess)) if excess else ""
    if stability != "stable":
        bad = [z for z in ev if z.real >= -1e-9 * max(1.0, abs(z))]
        where = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in bad if z.imag >= 0)
        what = "in the right half plane" if stability == "unstable" else "on the imaginary axis"
        return (f"the loop as built is {stability.upper()}: closed-loop eigenvalue(s) {where} 1/s {what}; "
                f"{need}{lack}{more}.")
    if err > 1e-6 * max(1.0, float(np.max(np.abs(d.target_eigenvalues)))):
        return (f"the closed-loop eigenvalues are not the targets (off by up to {err:.3g} 1/s): {need}{lack}{more}.")
    return None


def run(args) -> int:
    gamma = _floats(args.gamma) if args.gamma else [-(w ** 2) for w in _floats(args.frequencies_rad_s)]
    res = design(args.params, gamma, args.decay)
    if args.json:
        print(dump_json(res))
        if res["warning"]:
            print(f"torsion design modal: warning: {res['warning']}", file=sys.stderr)
        return 0
    fmt = lambda v: ", ".join(f"{x:.6g}" for x in np.atleast_1d(v))  # noqa: E731
    print(f"modal design for {res['params']} ({res['units']}), gamma [{fmt(res['gamma'])}], decay {res['decay_1_s']:g} 1/s")
    print(f"  H = [{fmt(res['H'])}]   input gain {res['input_gain']:.6g}   drive damping {res['drive_damping']:.6g}")
    print(f"  damping needed [{fmt(res['damping'])}], deficit on inertias 2..m [{fmt(res['damping_deficit'])}]")
    print("  closed-loop eigenvalues: " + ", ".join(f"{r:.6g}{i:+.6g}j" for r, i in res["closed_loop_eigenvalues"]))
    print(f"  closed loop as built: {res['stability']}")
    if res["warning"]:
        print(f"  WARNING: {res['warning']}")
    return 0
