"""``torsion design modal``: Whalley & Ebrahimi output-feedback gains for an m-inertia chain;
``torsion design notch``: PD + notch at a parameter set's w_r, written as a controller config.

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
from argparse import Namespace
from typing import Any

import numpy as np

from torsion import params as params_mod
from torsion.cli._common import Subparsers, complex_pairs, dump_json
from torsion.errors import LawError
from torsion.laws.modal import ModalDesign, design_modal
from torsion.model import INPUTS


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise LawError(f"expected a comma-separated list of numbers, got {text!r}") from None


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser("design", help="controller design (modal output feedback, PD + notch)")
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
    n = dsub.add_parser("notch", help="PD + notch at a parameter set's w_r (e.g. a torsion fit result), "
                                      "written as a controller config; the predicted closed loop printed")
    n.add_argument("--params", required=True, help="parameter set: built-in name or YAML (e.g. fit/fit.yaml)")
    n.add_argument("--mode", choices=INPUTS, default="torque",
                   help="command the law outputs (the rig: duty)")
    n.add_argument("--dt-s", type=float, default=1e-3, help="loop period, s (the rig: its cycle period)")
    n.add_argument("--crossover-rad-s", type=float, default=0.0,
                   help="loop gain crossover, rad/s (P + notch: the highest with the margin up to this; "
                        "default w_ar/4 of the set)")
    n.add_argument("--pd", action="store_true", help="PD + notch (velocity feedback, crossover exactly there); "
                   "default P + notch, which needs no velocity reference")
    n.add_argument("--phase-margin-deg", type=float, default=45.0, help="phase margin at the crossover, deg")
    n.add_argument("--w0-rad-s", type=float, default=0.0, help="notch centre, rad/s (default the set's w_r)")
    n.add_argument("--width", type=float, default=0.04, help="notch pole damping ratio (+-4 %% band)")
    n.add_argument("--depth", type=float, default=0.0, help="notch zero damping ratio (0 = infinite)")
    n.add_argument("--command-limit", type=float, default=0.0, help="clip |command| (command units; 0 = none)")
    n.add_argument("--out", required=True, help="controller config to write (YAML, as torsion_control/config/: "
                   "a notch_controller section, for a run file's controller or the node's --params-file)")
    n.add_argument("--json", action="store_true", help="print the design and the predicted closed loop as JSON")
    n.set_defaults(func=run_notch)


def design(params_spec: str, gamma: list[float], decay_1_s: float) -> dict[str, Any]:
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


def _warning(p: params_mod.DriveParams, d: ModalDesign, ev: np.ndarray, stability: str, err: float) -> str | None:
    """Why the loop as built is not the design, or None."""
    short = [(k + 2, float(v)) for k, v in enumerate(d.damping_deficit) if v > 1e-9 * max(1.0, d.damping[k + 1])]
    excess = [(k + 2, float(-v)) for k, v in enumerate(d.damping_deficit) if -v > 1e-9 * max(1.0, d.damping[k + 1])]
    unit = "N m s/rad" if p.units == "SI" else "oz-in-s/rad"
    which = "inertia 2" if p.m == 2 else f"every inertia 2..{p.m}"
    need = (f"the method needs damping to ground 2 D J_k on {which} (brakes, tachos: the parameter set's "
            f"damping; the drive can add it on inertia 1 only)")
    lack = ("; this plant lacks " + ", ".join(f"{v:.4g} {unit} on inertia {k}" for k, v in short)) if short else ""
    more = (("; this plant has more on " + ", ".join(f"inertia {k} (+{v:.4g} {unit})" for k, v in excess))
            if excess else "")
    if stability != "stable":
        bad = [z for z in ev if z.real >= -1e-9 * max(1.0, abs(z))]
        where = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in bad if z.imag >= 0)
        what = "in the right half plane" if stability == "unstable" else "on the imaginary axis"
        return (f"the loop as built is {stability.upper()}: closed-loop eigenvalue(s) {where} 1/s {what}; "
                f"{need}{lack}{more}.")
    if err > 1e-6 * max(1.0, float(np.max(np.abs(d.target_eigenvalues)))):
        return (f"the closed-loop eigenvalues are not the targets (off by up to {err:.3g} 1/s): {need}{lack}{more}.")
    return None


def run(args: Namespace) -> int:
    gamma = _floats(args.gamma) if args.gamma else [-(w ** 2) for w in _floats(args.frequencies_rad_s)]
    res = design(args.params, gamma, args.decay)
    if args.json:
        print(dump_json(res))
        if res["warning"]:
            print(f"torsion design modal: warning: {res['warning']}", file=sys.stderr)
        return 0
    def fmt(v: Any) -> str:
        return ", ".join(f"{x:.6g}" for x in np.atleast_1d(v))
    print(f"modal design for {res['params']} ({res['units']}), gamma [{fmt(res['gamma'])}], "
          f"decay {res['decay_1_s']:g} 1/s")
    print(f"  H = [{fmt(res['H'])}]   input gain {res['input_gain']:.6g}   drive damping {res['drive_damping']:.6g}")
    print(f"  damping needed [{fmt(res['damping'])}], deficit on inertias 2..m [{fmt(res['damping_deficit'])}]")
    print("  closed-loop eigenvalues: " + ", ".join(f"{r:.6g}{i:+.6g}j" for r, i in res["closed_loop_eigenvalues"]))
    print(f"  closed loop as built: {res['stability']}")
    if res["warning"]:
        print(f"  WARNING: {res['warning']}")
    return 0


def design_notch_file(params_spec: str, out: str, *, mode: str = "torque", dt_s: float = 1e-3,
                      crossover_rad_s: float = 0.0, phase_margin_deg: float = 45.0, w0_rad_s: float = 0.0,
                      width: float = 0.04, depth: float = 0.0, command_limit: float = 0.0,
                      pd: bool = False) -> dict[str, Any]:
    """Design PD + notch (torsion.laws.notch.design_notch) for a parameter set, write the controller
    config ``out`` and return its predicted sampled closed loop (``torsion closed-loop``'s figures)."""
    from pathlib import Path

    from torsion.cli.closed_loop import analyse
    from torsion.laws.config import write_controller_file
    from torsion.laws.notch import design_notch
    from torsion.model import ChainModel
    p = params_mod.load(params_spec)
    mdl = ChainModel(p, mode)
    lam = np.linalg.eigvals(np.linalg.solve(mdl.J[1:, 1:], mdl.K[1:, 1:])).real
    w_ar = float(np.sqrt(np.min(lam)))
    wc = crossover_rad_s or w_ar / 4
    law = design_notch(mdl, dt_s, crossover_rad_s=wc, phase_margin_deg=phase_margin_deg, w0_rad_s=w0_rad_s or None,
                       width=width, depth=depth, velocity=pd)
    spec = str(Path(params_spec).resolve()) if Path(params_spec).is_file() else params_spec
    path = write_controller_file(out, {
        "law": "notch", "params": spec, "kp": law.kp, "kd": law.kd, "notch_w_rad_s": law.w0_rad_s,
        "notch_width": width, "notch_depth": depth, "mode": mode, "command_limit": float(command_limit),
        "period_s": float(dt_s)})
    res = analyse(str(path), None, dt_s)
    if res["stability"] != "stable":
        path.unlink()
        raise LawError(f"the PD + notch designed for {p.name} (kp {law.kp:.4g}, kd {law.kd:.4g}) is {res['reason']} "
                       f"Not written: choose a lower --crossover-rad-s")
    head = (f"# torsion design notch --params {params_spec} --mode {mode} --dt-s {dt_s:g}{' --pd' if pd else ''}: "
            f"{'PD' if pd else 'P'} + notch at w0 = "
            f"{law.w0_rad_s:.4f} rad/s (+-{100 * width:g} %), {'PD' if pd else 'P'} with {phase_margin_deg:g} deg of "
            f"phase margin asked at {'' if pd else 'up to '}{wc:.4g} rad/s, designed at period_s {dt_s:g} s.\n"
            f"# Predicted at dt {dt_s:g} s (torsion closed-loop --controller {path.name} --dt-s {dt_s:g}): "
            f"{res['stability']}, phase margin {res['phase_margin_deg']:.3g} deg at {res['phase_margin_w_rad_s']:.4g} "
            f"rad/s, gain margin {res['gain_margin_db']:.3g} dB\n")
    path.write_text(head + path.read_text())
    return {"params": p.name, "mode": mode, "dt_s": dt_s, "crossover_rad_s": res["phase_margin_w_rad_s"],
            "phase_margin_target_deg": phase_margin_deg,
            "kp": law.kp, "kd": law.kd, "notch_w_rad_s": law.w0_rad_s, "notch_width": width, "notch_depth": depth,
            "period_s": float(dt_s), "file": str(path), "closed_loop": res}


def run_notch(args: Namespace) -> int:
    res = design_notch_file(args.params, args.out, mode=args.mode, dt_s=args.dt_s, crossover_rad_s=args.crossover_rad_s,
                            phase_margin_deg=args.phase_margin_deg, w0_rad_s=args.w0_rad_s, width=args.width,
                            depth=args.depth, command_limit=args.command_limit, pd=args.pd)
    if args.json:
        print(dump_json(res))
        return 0
    cl = res["closed_loop"]
    print(f"{'PD' if res['kd'] else 'P'} + notch for {res['params']} ({res['mode']}, dt {res['dt_s']:g} s): "
          f"kp {res['kp']:.6g} per rad, "
          f"kd {res['kd']:.6g} per rad/s, notch {res['notch_w_rad_s']:.4f} rad/s +-{100 * res['notch_width']:g} %")
    print(f"  predicted: {cl['stability']}, phase margin {cl['phase_margin_deg']:.3g} deg at "
          f"{cl['phase_margin_w_rad_s']:.4g} rad/s, gain margin {cl['gain_margin_db']:.3g} dB at "
          f"{cl['gain_margin_w_rad_s']:.4g} rad/s")
    if "resonant_peak_band_rad_s" in cl:
        lo, hi = cl["resonant_peak_band_rad_s"]
        print(f"  resonant peak {cl['resonant_peak_db']:.2f} dB at {cl['resonant_peak_w_rad_s']:.2f} rad/s "
              f"(max |th_a/r| with r' and r'' as the analyzer sends them, over w_ar/2..1.5 w_r = "
              f"{lo:.4g}..{hi:.4g} rad/s)")
    print(f"wrote {res['file']}")
    return 0
