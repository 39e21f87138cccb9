"""``torsion closed-loop``: the sampled-data closed loop of a plant and a linear law.

    torsion closed-loop --controller torsion_control/config/notch.yaml --json
    torsion closed-loop --params lofaro2008 --controller p.yaml --dt-s 1e-4 --json

The controller FILE is a controller node's YAML (``<node>: ros__parameters:``
with ``law:``) or a flat mapping; laws p, notch, lowpass, re, modal (SMC is
nonlinear). The plant is --params (default: the file's ``params``), driven
by the law's command (torque or voltage), sampled at --dt-s with the command
held over each period, exactly as in lockstep (torsion.laws.closed_loop).

JSON keys (``--json``):
  params, units, law, input, dt_s
  stability                 stable | marginal (pole on the unit circle, e.g. a rate loop's integrator) | unstable
  poles_z                   closed-loop poles in z, [re, im]
  poles_s                   the same as s = ln(z)/dt, [re, im] 1/s
  rightmost_pole_s          [re, im] of the pole with the largest real part, 1/s
  continuous_poles_s        poles of the continuous loop (static laws only), [re, im] 1/s
  gain_margin_db, gain_margin_w_rad_s, phase_margin_deg, phase_margin_w_rad_s
                            loop broken at the plant input (torsion.laws.closed_loop.SampledLoop.margins)
  m = 2 only: resonant_peak_db, resonant_peak_w_rad_s
                            max |th_a / r| in [w_ar/2, 1.5 w_r], dB
              tr_mag_change_db, tr_phase_change_deg, db_separation_db, slope_order
                            torsion.laws.closed_loop.resonance_metrics of th_a / r
"""
from __future__ import annotations

import numpy as np

from torsion import params as params_mod
from torsion.cli._common import complex_pairs, dump_json
from torsion.errors import LawError
from torsion.laws import LinearLaw, build_law, read_node_yaml
from torsion.laws import closed_loop as cl
from torsion.model import ChainModel


def add_parser(sub) -> None:
    p = sub.add_parser("closed-loop", help="sampled closed-loop poles, margins and resonant peak of a linear law")
    p.add_argument("--controller", required=True, help="controller YAML (a torsion_control/config/*.yaml file)")
    p.add_argument("--params", default=None, help="plant parameter set (default: the controller file's params)")
    p.add_argument("--dt-s", type=float, default=1e-3, help="loop period, s (default 1e-3, the plant's default)")
    p.add_argument("--json", action="store_true", help="print JSON (keys in the module docstring)")
    p.set_defaults(func=run)


def analyse(controller_file: str, params_spec: str | None = None, dt_s: float = 1e-3) -> dict:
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
    if law.lti(dt_s).n_states == 0:
        A, _ = cl.continuous_loop_matrix(mdl, law)
        res["continuous_poles_s"] = complex_pairs(np.linalg.eigvals(A))
    res.update(loop.margins())
    if p.m == 2:
        mt = ChainModel(p)
        res.update(cl.resonant_peak(loop, (0.5 * mt.w_ar_rad_s, 1.5 * mt.w_r_rad_s)))
        res.update(cl.resonance_metrics(loop.response, mt.w_ar_rad_s, mt.w_r_rad_s))
    return res


def run(args) -> int:
    res = analyse(args.controller, args.params, args.dt_s)
    if args.json:
        print(dump_json(res))
        return 0
    print(f"{res['law']} on {res['params']} ({res['input']} input), dt {res['dt_s']:g} s: {res['stability']}")
    r = res["rightmost_pole_s"]
    print(f"  rightmost pole {r[0]:.6g} +- {r[1]:.6g}j 1/s")
    print(f"  gain margin {res['gain_margin_db']:.3g} dB at {res['gain_margin_w_rad_s']:.4g} rad/s, "
          f"phase margin {res['phase_margin_deg']:.3g} deg at {res['phase_margin_w_rad_s']:.4g} rad/s")
    if "resonant_peak_db" in res:
        print(f"  resonant peak {res['resonant_peak_db']:.2f} dB at {res['resonant_peak_w_rad_s']:.2f} rad/s; "
              f"TR magnitude change {res['tr_mag_change_db']:.2f} dB, phase change {res['tr_phase_change_deg']:.2f} deg")
    return 0
