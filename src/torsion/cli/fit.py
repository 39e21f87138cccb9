"""``torsion fit SOURCE --structure STRUCT``: identify the drive's physical parameters from a sweep.

    torsion fit bags/open_loop --structure two-inertia --out out/fit
    torsion fit low/bag high/bag --structure two-inertia --input duty --motor lofaro2008 --drive-pole --delay
    torsion fit rig/bode.json --structure two-inertia --input duty --motor lofaro2008 --drive-pole --delay

SOURCE is a bag folder (recomputed from its raw signals as ``torsion bode``
does) or a ``bode.json`` (keys read: ``points[].w_rad_s``, ``gain_db``,
``phase_deg``, and ``coherence`` / ``quality`` when present; ``dt_s``,
``input``, ``output``, ``injection``, ``units`` at the top level when present).
STRUCT is ``two-inertia`` or ``chain:M``. The model is sampled through a ZOH at
each source's own dt_s; points at or above a source's Nyquist and points below the
coherence floor are left out (printed as warnings, listed in fit.json). Weighted
least squares (scipy least_squares) on the log response, weights from the coherence
(or the quality); starting values from the measured w_ar, w_r and the low-frequency
asymptote.

--input voltage|duty adds the motor electrics, which the response cannot
separate from the inertias (the torque constant scales with them): they are
held at --motor SET's values (or --fix motor.KEY=VALUE); --free one of
motor.resistance, motor.inductance, motor.back_emf (duty: motor.supply_voltage)
to fit it as well. An unidentifiable combination is refused, naming it.

A bag of a closed-loop sweep (the analyzer at the controller's reference) is identified with the
controller in place: the plant is (Y/R) / (U/R), output and command each against the injected r,
and the command is checked against the known controller (--controller FILE, else the bag's run
recipe); a command that does not match it is refused (torsion.fit.closed_loop).

Writes into --out (default: next to SOURCE, folder ``fit``): ``fit.yaml``
(a parameter file for ``torsion model``, the plant node and the emulator),
``fit.json``, ``fit.png``, ``report.md``. JSON keys: see torsion.fit.report.
"""
from __future__ import annotations

from argparse import Namespace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from torsion.cli._common import Subparsers
from torsion.jsonio import dump_json
from torsion.model import INPUTS

if TYPE_CHECKING:
    from torsion.fit.data import FrequencyData
    from torsion.fit.space import Space


def add_parser(sub: Subparsers) -> None:
    import argparse
    p = sub.add_parser("fit", help="fit a two-inertia / chain model (and drive pole, delay) to a measured response",
                       description=__doc__.split("\n", 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", nargs="+", help="bag folder (or .mcap) of a sweep, or a bode.json; several: their "
                   "points together (one plant, one input; e.g. a low band and a high band)")
    p.add_argument("--structure", required=True, help="two-inertia | chain:M (M inertias)")
    p.add_argument("--input", choices=INPUTS,
                   help="plant input of the data (default: the data's, else torque)")
    p.add_argument("--motor", help="parameter set (name or YAML) whose motor electrics are held (voltage/duty input)")
    p.add_argument("--drive-pole", action="store_true", help="fit a first-order drive lag p/(s + p): voltage/duty: "
                   "on the applied voltage (motor.drive_pole_rad_s); torque: the current loop's lag (torque_lag_rad_s)")
    p.add_argument("--delay", action="store_true", help="fit a pure input delay")
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a parameter (YAML path such as damping[1], couplers[0].damping, or J_a, B_L, K_t, p, "
                        "tau), repeatable")
    p.add_argument("--free", action="append", default=[], metavar="NAME",
                   help="also fit this motor parameter (e.g. motor.back_emf), repeatable")
    p.add_argument("--controller", metavar="FILE", help="closed-loop sweep (reference injection): the controller "
                   "that ran, a controller YAML (<law>_controller: ros__parameters, e.g. the run folder's "
                   "controller.yaml or torsion design's) or a shipped config name; default: the bag's run recipe")
    p.add_argument("--units", choices=("SI", "oz-in"), help="unit system of the data when SOURCE does not say")
    p.add_argument("--out", help="output folder (default: SOURCE's folder / fit)")
    p.add_argument("--json", action="store_true", help="print fit.json")
    p.set_defaults(func=run)


def _fixes(items: list[str]) -> dict[str, float]:
    from torsion.fit import FitError
    out = {}
    for it in items:
        name, sep, val = it.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name.strip()] = float(val)
        except ValueError:
            raise FitError(f"--fix wants NAME=VALUE with a number, got {it!r}") from None
    return out


def prepare(args: Namespace) -> tuple[FrequencyData, Space, str, dict[str, Any]]:
    """Data, space, units and fixed values from the command line (errors name what is wrong)."""
    from torsion import params as params_mod
    from torsion.fit import FitError, Space, load, parse_structure
    from torsion.fit.data import merge
    from torsion.fit.space import MOTOR_KEYS
    m = parse_structure(args.structure)
    data = merge([load(s, controller=args.controller) for s in args.source])
    inp = args.input or data.input or "torque"
    if args.input and data.input and args.input != data.input:
        raise FitError(f"--input {args.input} but {data.source} was swept with {data.input} input")
    space = Space(m, inp, drive_pole=args.drive_pole, delay=args.delay)
    fixed = {space.canonical(k): v for k, v in _fixes(args.fix).items()}
    units = data.units or args.units
    if inp != "torque":
        if args.motor:
            mp = params_mod.load(args.motor)
            if mp.motor is None:
                raise FitError(f"--motor {args.motor}: that parameter set has no motor electrics")
            if units and mp.units != units:
                raise FitError(f"--motor {args.motor} is in {mp.units} units, the data in {units}")
            units = units or mp.units
            for k in MOTOR_KEYS:
                if f"motor.{k}" in space.names:
                    fixed.setdefault(f"motor.{k}", float(getattr(mp.motor, k)))
        missing = [n for n in space.electrics if n not in fixed]
        if missing:
            raise FitError(f"--input {inp} needs the motor electrics, which the response cannot separate from the "
                           f"inertias: give --motor SET or --fix for {', '.join(missing)}")
    if units is None:
        raise FitError(f"{data.source} does not say its units: give --units SI or --units oz-in")
    if data.units and args.units and args.units != data.units:
        raise FitError(f"--units {args.units} but {data.source} is in {data.units}")
    return data, space, units, fixed


def run(args: Namespace) -> int:
    import sys

    from torsion.fit import fit
    from torsion.fit.report import summary, write_outputs
    data, space, units, fixed = prepare(args)
    for x in data.left_out:
        print(f"torsion fit: warning: {x['source']}: point at {x['w_rad_s']:.4g} rad/s left out: {x['reason']}",
              file=sys.stderr)
    if args.controller and not data.closed_loop:
        print(f"torsion fit: warning: --controller {args.controller} is not used: no source is a closed-loop sweep",
              file=sys.stderr)
    for cl in data.closed_loop:
        c = cl["check"]
        print(f"torsion fit: {cl['source']}: closed loop (reference injection), plant = (Y/R) / (U/R); the command "
              f"against the {cl['controller']['law']} law from {cl['controller']['from']}: largest mismatch "
              f"{c['max_gain_db']:+.3f} dB, {c['max_phase_deg']:+.2f} deg over {c['points']} points (tolerance "
              f"{c['tolerance_db']:g} dB / {c['tolerance_deg']:g} deg)", file=sys.stderr)
    res = fit(data, space, units=units, fixed=fixed, free_extra=tuple(args.free))
    src = Path(args.source[0])
    out = Path(args.out) if args.out else (src if src.is_dir() else src.parent) / "fit"
    files = write_outputs(res, out)
    if args.json:
        print(dump_json(summary(res)))
        return 0
    s = summary(res)
    print(f"{s['structure']} ({space.input} input), {s['points']} points: converged {s['converged']}, residual "
          f"{s['residual_gain_db_rms']:.3g} dB / {s['residual_phase_deg_rms']:.3g} deg rms")
    for k in res.free:
        print(f"  {k:26s} {res.values[k]:12.6g} +- {res.std[k]:.3g} {space.unit(k, units)}")
    print(f"  w_ar {s['w_ar_rad_s']:.3f} rad/s, w_r {s['w_r_rad_s']:.3f} rad/s")
    if res.poorly_determined:
        print(f"  poorly determined (std > 50 %): {', '.join(res.poorly_determined)}: --fix them or widen the band")
    for ns in res.not_separated:
        print(f"  not separated by the data: {', '.join(ns['parameters'])} (correlation up to "
              f"{ns['max_correlation']:.3f}): --fix one of them")
    for f in files:
        print(f"wrote {f}")
    return 0
