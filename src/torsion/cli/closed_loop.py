"""``torsion closed-loop``: the sampled-data closed loop of a plant and a linear law.

    torsion closed-loop --controller torsion_control/config/notch.yaml --json
    torsion closed-loop --params lofaro2008 --controller p.yaml --dt-s 1e-4 --json

The controller FILE is a controller node's YAML (``<node>: ros__parameters:``
with ``law:``) or a flat mapping; laws p, notch, lowpass, re, modal (SMC is
nonlinear). The plant is --params (default: the file's ``params``), driven
by the law's command (torque or voltage), sampled at --dt-s with the command
held over each period, exactly as in lockstep (torsion.laws.closed_loop). The
response r -> th_a is the one the nodes run and a sweep measures: the reference
with its exact derivatives r' and r'' (as the analyzer sends them; a law with
velocity feedback reads r'), the prediction ``torsion bode --law`` and
``torsion sweep`` draw (torsion.fr.compare.predicted_response).

JSON keys (``--json``):
  params, units, law, input, dt_s
  stability                 stable | marginal (pole on the unit circle, e.g. a rate loop's integrator) | unstable
  reason                    why, in words: the growing (or undamped) pole and the margin that is negative
                            there (which margin, at what frequency); for a stable loop its slowest mode
  poles_z                   closed-loop poles in z, [re, im]
  poles_s                   the same as s = ln(z)/dt, [re, im] 1/s
  rightmost_pole_s          [re, im] of the pole with the largest real part, 1/s
  continuous_poles_s        poles of the continuous loop (static laws only), [re, im] 1/s
  gain_margin_db, gain_margin_w_rad_s, phase_margin_deg, phase_margin_w_rad_s
                            loop broken at the plant input (torsion.laws.closed_loop.SampledLoop.margins);
                            null where there is no such crossover (gain margin: no phase crossover with
                            |L| < 1 up to Nyquist; phase margin: |L| never crosses 1)
  crossovers                {"gain": [[w_rad_s, phase_margin_deg], ...], "phase": [[w_rad_s, gain_margin_db], ...]}:
                            every crossover of |L| = 1 and of arg L = -180 deg (negative margins included)
  nyquist_rad_s             pi / dt_s
  m = 2 only: resonant_peak_db, resonant_peak_w_rad_s
                            max |th_a / r| in resonant_peak_band_rad_s = [w_ar/2, 1.5 w_r] of the plant, dB
                            (the band is searched only: a maximum at its edge is the edge's gain)
              tr_mag_change_db, tr_phase_change_deg, db_separation_db, slope_order
                            torsion.laws.closed_loop.resonance_metrics of th_a / r
"""
from __future__ import annotations

import math
from argparse import Namespace
from typing import Any

import numpy as np

from torsion import params as params_mod
from torsion.cli._common import Subparsers, complex_pairs, dump_json
from torsion.errors import LawError
from torsion.laws import LinearLaw, build_law, read_node_yaml
from torsion.laws import closed_loop as cl
from torsion.model import ChainModel


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser("closed-loop", help="sampled closed-loop poles, margins and resonant peak of a linear law")
    p.add_argument("--controller", required=True, help="controller YAML (a torsion_control/config/*.yaml file)")
    p.add_argument("--params", default=None, help="plant parameter set (default: the controller file's params)")
    p.add_argument("--dt-s", type=float, default=1e-3, help="loop period, s (default 1e-3, the plant's default)")
    p.add_argument("--json", action="store_true", help="print JSON (keys in the module docstring)")
    p.set_defaults(func=run)


def analyse(controller_file: str, params_spec: str | None = None, dt_s: float = 1e-3) -> dict[str, Any]:
    cfg = read_node_yaml(controller_file)
    law = build_law(cfg)
    if not isinstance(law, LinearLaw):
        raise LawError(f"law {law.name!r} is nonlinear: closed-loop analysis covers p, notch, lowpass, re, modal")
    p = params_mod.load(params_spec or cfg.get("params", "lofaro2008"))
    mdl = ChainModel(p, law.mode)
    loop = cl.sampled_loop(mdl, law, dt_s)
    ps = loop.poles_s
    res = {"params": p.name, "units": p.units, "law": law.name, "input": law.mode, "dt_s": dt_s,
           "stability": loop.stability, "poles_z": complex_pairs(loop.poles_z), "poles_s": complex_pairs(ps),
           "rightmost_pole_s": [float(ps[np.argmax(ps.real)].real), float(abs(ps[np.argmax(ps.real)].imag))]}
    if law.lti(dt_s).n_states == 0 and not mdl.delay_s:     # (a delay has no continuous-pole form)
        A, _ = cl.continuous_loop_matrix(mdl, law)
        res["continuous_poles_s"] = complex_pairs(np.linalg.eigvals(A))
    res.update(loop.margins())
    cross = loop.crossovers()
    res["crossovers"] = {k: [list(t) for t in v] for k, v in cross.items()}
    res["nyquist_rad_s"] = math.pi / dt_s
    res["reason"] = explain(loop, cross)
    if p.m == 2:
        from torsion.fr.compare import predicted_response
        mt = ChainModel(p)
        resp = predicted_response(loop)            # r with r' and r'', as the analyzer's sweep sends them
        band = (0.5 * mt.w_ar_rad_s, 1.5 * mt.w_r_rad_s)
        res.update(cl.resonant_peak(loop, band, response=resp))
        res["resonant_peak_band_rad_s"] = [float(band[0]), float(band[1])]
        res.update(cl.resonance_metrics(resp, mt.w_ar_rad_s, mt.w_r_rad_s))
    return res


def _pole_text(z: complex, s: complex, dt_s: float) -> tuple[str, float | None]:
    """A pole in words, and the frequency (rad/s) at which it oscillates (None: not oscillating)."""
    if abs(z.imag) <= 1e-9 * max(1.0, abs(z)) and z.real < 0:
        return (f"a real pole at z = {z.real:.4g}: the loop alternates sign every sample (the Nyquist frequency "
                f"{math.pi / dt_s:.6g} rad/s)"), math.pi / dt_s
    if abs(s.imag) <= 1e-9 * max(1.0, abs(s)):
        return f"a real pole at s = {s.real:.4g} 1/s (z = {z.real:.8g})", None
    return f"a pole pair at s = {s.real:.4g} +- {abs(s.imag):.6g}j 1/s", abs(s.imag)


def explain(loop: cl.SampledLoop, cross: dict[str, Any]) -> str:
    """Why the loop is stable, marginal or unstable, in one sentence or two (see the module docstring)."""
    z = loop.poles_z.astype(complex)
    s = loop.poles_s
    r = np.abs(z)
    if loop.stability == "unstable":
        kmax = int(np.argmax(r))
        what, w_p = _pole_text(z[kmax], s[kmax], loop.dt_s)
        grow = (f"growing {r[kmax]:.4g}x per sample" if z[kmax].real < 0 and abs(z[kmax].imag) < 1e-9 * r[kmax]
                else f"growing with time constant {1.0 / s[kmax].real:.3g} s")
        bad = ([("phase", w, m) for w, m in cross["gain"] if m < 0]
               + [("gain", w, m) for w, m in cross["phase"] if m < 0])
        text = f"unstable: {what}, {grow}."
        if bad:
            ref = w_p if w_p else min(w for _, w, _ in bad)
            kind, w, m = min(bad, key=lambda t: abs(math.log(t[1] / ref)))
            if kind == "phase":
                text += (f" The loop gain crosses 0 dB at {w:.4g} rad/s with phase margin {m:.3g} deg "
                         f"(past -180 deg).")
            else:
                text += (f" Where the loop phase is -180 deg, at {w:.6g} rad/s, the loop gain is {-m:+.3g} dB: "
                         f"gain margin {m:.3g} dB.")
        else:
            text += " No classical margin is negative (several crossovers): the poles decide."
        return text
    if loop.stability == "marginal":
        on = np.flatnonzero(np.abs(r - 1.0) <= 1e-9)
        parts = []
        for k in on:
            if abs(z[k] - 1.0) <= 1e-6:
                parts.append("a pole at z = 1 (an integrator: a state no feedback reaches, e.g. th_a of a rate "
                             "loop, which integrates the controlled velocity)")
            else:
                parts.append(_pole_text(z[k], s[k], loop.dt_s)[0] + " on the unit circle (undamped)")
        text = "marginal: " + "; ".join(dict.fromkeys(parts)) + "; every other pole is inside the unit circle."
    else:
        text = "stable: every pole is inside the unit circle."
    inside = np.flatnonzero(r < 1.0 - 1e-9)
    osc = [k for k in inside if abs(s[k].imag) > 1e-9 * max(1.0, abs(s[k]))]
    if osc:
        k = min(osc, key=lambda i: -s[i].real / abs(s[i]))
        text += (f" Least damped mode: {abs(s[k].imag):.5g} rad/s, damping ratio {-s[k].real / abs(s[k]):.3g}.")
    return text


def _margin_lines(res: dict[str, Any]) -> list[str]:
    cg, cp = res["crossovers"]["gain"], res["crossovers"]["phase"]
    if math.isfinite(res["phase_margin_deg"]):
        pm = f"phase margin {res['phase_margin_deg']:.3g} deg at {res['phase_margin_w_rad_s']:.4g} rad/s"
    else:
        pm = "phase margin: none (|L| never crosses 0 dB from 0.1 rad/s to Nyquist)"
    if math.isfinite(res["gain_margin_db"]):
        w = res["gain_margin_w_rad_s"]
        gm = (f"gain margin {res['gain_margin_db']:.3g} dB at {w:.4g} rad/s"
              + (" (the Nyquist frequency)" if w == res["nyquist_rad_s"] else ""))
    elif cp:
        gm = "gain margin: none positive (|L| > 1 at every phase crossover)"
    else:
        gm = ("gain margin: unbounded (the phase never reaches -180 deg up to Nyquist, "
              f"{res['nyquist_rad_s']:.5g} rad/s)")
    out = [f"  {pm}; {gm}"]
    if len(cg) > 1 or len(cp) > 1 or (cp and not math.isfinite(res["gain_margin_db"])):
        def fmt(ts: list[tuple[float, float]]) -> str:
            return ", ".join(f"{w:.4g}: {m:+.3g}" for w, m in ts[:8]) + (" ..." if len(ts) > 8 else "")
        out.append(f"  crossovers: |L| = 1 at (rad/s: PM deg) {fmt(cg) or 'none'}; "
                   f"arg L = -180 deg at (rad/s: GM dB) {fmt(cp) or 'none'}")
    return out


def run(args: Namespace) -> int:
    res = analyse(args.controller, args.params, args.dt_s)
    if args.json:
        print(dump_json(res))
        return 0
    print(f"{res['law']} on {res['params']} ({res['input']} input), dt {res['dt_s']:g} s: {res['stability']}")
    print(f"  {res['reason']}")
    r = res["rightmost_pole_s"]
    print(f"  rightmost pole {r[0]:.6g} +- {r[1]:.6g}j 1/s")
    for line in _margin_lines(res):
        print(line)
    if "resonant_peak_db" in res:
        lo, hi = res["resonant_peak_band_rad_s"]
        at = res["resonant_peak_w_rad_s"]
        edge = " (the band's edge: no peak inside it)" if min(abs(at / w - 1) for w in (lo, hi)) < 1e-3 else ""
        print(f"  resonant peak {res['resonant_peak_db']:.2f} dB at {res['resonant_peak_w_rad_s']:.2f} rad/s{edge} "
              f"(max |th_a/r|, r with r' and r'' as the analyzer sends them, over w_ar/2..1.5 w_r = "
              f"{lo:.4g}..{hi:.4g} rad/s); "
              f"TR magnitude change {res['tr_mag_change_db']:.2f} dB, "
              f"phase change {res['tr_phase_change_deg']:.2f} deg")
    return 0
