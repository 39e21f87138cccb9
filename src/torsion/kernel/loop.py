"""The compiled sample loop (imported, and so compiled or loaded from the disk cache, on first use).

Two loops over plain float arrays, each calling the one formula of the plant
(:func:`torsion.sim.plant.zoh_step`, :func:`torsion.sim.plant.plant_outputs`), of the law
(:func:`torsion.laws.base.lti_update`, :func:`torsion.laws.smc.smc_update`, or the analyzer's
weak loop :func:`torsion.fr.loop.weak_command`), compiled by :func:`torsion.kernel.jit.compiled`:

* :func:`sweep_stretch`: samples j0 .. j0 + n - 1 of one stepped-sine point, with the excitation
  A sin(w j dt) (and its derivatives), the injection (:mod:`torsion.sim.injection`), the response
  pair, and the sweep's per-sample guards as thresholds: non-finite signals, output and command
  limits, the window's divergence guard (per excitation period). It stops *before* a sample that
  trips one (the caller feeds that sample to the SweepMachine, which words the abort).
* :func:`series`: a time series of the lockstep loop against given reference samples (a step
  response), stopping after the first non-finite command, as torsion.laws.simulate.

The signal vector ``sig`` a law reads from: the plant outputs (positions, velocities,
accelerations, current (NaN without motor electrics), torque), the voltage acting, then
reference position, velocity, acceleration. ``ip`` (ints) and ``fp`` (floats) carry the sizes
and settings, see :data:`IP` and :data:`FP`.
"""
from __future__ import annotations

import math

import numpy as np

from torsion.fr.loop import weak_command
from torsion.fr.windows import ring_change as _ring_change_py
from torsion.kernel.jit import borrowed, compiled
from torsion.laws.base import lti_update
from torsion.laws.smc import smc_update
from torsion.sim.plant import plant_outputs, zoh_step

#: ip: integer settings (index: meaning); the settling search's entries are updated by the loop
IP = ("nx", "e0", "enabled", "delayed", "has_current", "m", "kind", "injection", "output_index", "period",
      "settle", "extra_periods", "max_extra_periods", "searching")
#: fp: float settings
FP = ("volts_per_unit", "amplitude", "w_rad_s", "dt_s", "output_limit", "command_limit", "divergence_growth",
      "settle_tol")

_lti = compiled(lti_update, inline=True)
_smc = compiled(smc_update, inline=True)
_zoh = compiled(zoh_step, inline=True)
_outputs = compiled(plant_outputs, inline=True)
_weak = compiled(weak_command, inline=True)
ring_change = compiled(_ring_change_py)
_b = borrowed()


def _measure(z: np.ndarray, C: np.ndarray, D: np.ndarray, ip: np.ndarray, fp: np.ndarray, held: np.ndarray,
             rows: np.ndarray, sig: np.ndarray, y: np.ndarray) -> None:
    """sig[:outputs + 1] = the plant's measurement at this sample (PlantSim.measurement), the
    outputs in ``rows`` (those read; the others stay 0)."""
    nx, delayed, has_current, m = ip[0], ip[3], ip[4], ip[5]
    acting = z[len(z) - 1] if delayed else held[0]
    _outputs(z, C, D, acting, nx, rows, y)
    ny = len(y)
    for i in range(ny):
        sig[i] = y[i]
    if not has_current:
        sig[3 * m] = math.nan
    sig[ny] = acting * fp[0]


def _law(kind: int, par: np.ndarray, state: np.ndarray, diag: np.ndarray, pick: np.ndarray, sig: np.ndarray,
         v: np.ndarray) -> float:
    """The law's command from the signals it needs (NaN, state untouched, if one is not finite)."""
    for i in range(len(pick)):
        v[i] = sig[pick[i]]
        if not math.isfinite(v[i]):
            return math.nan
    if kind == 1:
        return _lti(state, par, v)
    if kind == 2:
        return _smc(par, v, diag)
    return math.nan


def _step_plant(z: np.ndarray, A: np.ndarray, B: np.ndarray, ip: np.ndarray, held: np.ndarray, u: float,
                scratch: np.ndarray) -> None:
    """PlantSim.step(u): hold u (0 when disabled) and advance one sample."""
    enabled = ip[2] != 0
    held[0] = u if enabled else 0.0
    _zoh(z, A, B, held[0], ip[1], ip[0], enabled, scratch)


_measure_c = compiled(_measure, inline=True)
_law_c = compiled(_law, inline=True)
_step_plant_c = compiled(_step_plant, inline=True)


def _sweep_stretch(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, z: np.ndarray, held: np.ndarray,
                   ip: np.ndarray, fp: np.ndarray, par: np.ndarray, state: np.ndarray, diag: np.ndarray,
                   pick: np.ndarray, rows: np.ndarray, div: np.ndarray, su: np.ndarray, sy: np.ndarray,
                   off: np.ndarray, j0: int, n: int, rec: np.ndarray, work: tuple[np.ndarray, ...]) -> int:
    """Samples j0 .. j0 + n - 1 of a point (module docstring). ``div`` = [y0, period peak, first
    period's peak (NaN: none yet)] of the divergence guard, updated; ``rec`` (5 x n) gets per sample
    the excitation, the pair's input and output, the command and the plant output.

    Adaptive settling (ip "searching" 1, sequential: torsion.fr.windows.settle_search): the last
    two periods of settling are kept in the rings su, sy (the window's own), and at the last
    settling sample the settled test (torsion.fr.windows.ring_change at the offsets ``off``) runs:
    settled, or at the most extra periods, the search ends (ip "searching" 0) and the loop returns
    after that sample; else settling goes on one period ("settle", "extra_periods" updated).

    Returns the samples done: n, the samples up to the end of a settling search, or the index of
    the first sample that trips a guard (recorded, the plant not stepped).

    ``work``: the loop's own signal vectors (:func:`torsion.kernel.loop_arrays`). Every array is
    rebound to a borrowed view first (:func:`torsion.kernel.jit.borrowed`: no reference counting
    per sample)."""
    A, B, C, D, z, held, ip, fp = _b(A), _b(B), _b(C), _b(D), _b(z), _b(held), _b(ip), _b(fp)
    par, state, diag, pick, rows, div = _b(par), _b(state), _b(diag), _b(pick), _b(rows), _b(div)
    su, sy, off, rec = _b(su), _b(sy), _b(off), _b(rec)
    sig, y, v, scratch = _b(work[0]), _b(work[1]), _b(work[2]), _b(work[3])
    ny = len(D)
    kind, inj, iy, period, m = ip[6], ip[7], ip[8], ip[9], ip[5]
    amp, w, dt, out_lim, cmd_lim, growth, tol = fp[1], fp[2], fp[3], fp[4], fp[5], fp[6], fp[7]
    size = len(su)
    y0, peak, first = div[0], div[1], div[2]
    done = n
    phase = (j0 + 1) % period           # (j + 1) % period, kept as a counter
    ring = j0 % size if size else 0     # j % size, likewise
    for i in range(n):
        j = j0 + i
        _measure_c(z, C, D, ip, fp, held, rows, sig, y)
        ph = w * j * dt
        r = amp * math.sin(ph)
        if inj == 1:
            sig[ny + 1] = r
            sig[ny + 2] = amp * w * math.cos(ph)
            sig[ny + 3] = -w * w * r
        out = sig[iy]
        if kind == 0:
            c = 0.0
            u = _weak(par[0], par[1], r, sig[0], sig[m])
        else:
            c = _law_c(kind, par, state, diag, pick, sig, v)
            u = c if inj == 1 else c + r
        if inj == 1:
            uin, yout = r, out
        elif inj == 2:
            uin, yout = u, -c
        else:
            uin, yout = u, out
        rec[0, i], rec[1, i], rec[2, i], rec[3, i], rec[4, i] = r, uin, yout, u, out
        if not (math.isfinite(uin) and math.isfinite(yout) and math.isfinite(u)):
            done = i
            break
        if (out_lim > 0 and abs(yout) > out_lim) or (cmd_lim > 0 and abs(u) > cmd_lim):
            done = i
            break
        # the window's divergence guard (torsion.fr.windows.SampleWindow.add)
        y0_new = yout if j == 0 else y0
        pk = max(peak, abs(yout - y0_new))
        first_new = first
        if phase == 0:
            if math.isnan(first):
                first_new = max(pk, 1e-300)
            elif pk > growth * first:
                done = i
                break
            pk = 0.0
        y0, peak, first = y0_new, pk, first_new
        phase = phase + 1 if phase + 1 < period else 0
        _step_plant_c(z, A, B, ip, held, u, scratch)
        if ip[13] != 0 and j < ip[10]:
            su[ring] = uin
            sy[ring] = yout
            ring = ring + 1 if ring + 1 < size else 0
            if j == ip[10] - 1:
                change = ring_change(su, sy, j + 1 - size, size, off, w, dt)
                if change <= tol or ip[11] >= ip[12]:
                    ip[13] = 0
                    done = i + 1
                    break
                ip[11] += 1
                ip[10] += period
    div[0], div[1], div[2] = y0, peak, first
    return done


def _series(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, z: np.ndarray, held: np.ndarray,
            ip: np.ndarray, fp: np.ndarray, par: np.ndarray, state: np.ndarray, diag: np.ndarray,
            pick: np.ndarray, rows: np.ndarray, ref: np.ndarray, pos: np.ndarray, vel: np.ndarray,
            cmd: np.ndarray, work: tuple[np.ndarray, ...]) -> int:
    """The lockstep loop over ref's rows (position, velocity, acceleration): the positions and
    velocities measured and the command of each sample; returns the samples done (the last one
    the first non-finite command, if any). ``work`` and the borrowed views: :func:`_sweep_stretch`."""
    A, B, C, D, z, held, ip, fp = _b(A), _b(B), _b(C), _b(D), _b(z), _b(held), _b(ip), _b(fp)
    par, state, diag, pick, rows = _b(par), _b(state), _b(diag), _b(pick), _b(rows)
    ref, pos, vel, cmd = _b(ref), _b(pos), _b(vel), _b(cmd)
    sig, y, v, scratch = _b(work[0]), _b(work[1]), _b(work[2]), _b(work[3])
    ny = len(D)
    kind, m = ip[6], ip[5]
    for k in range(ref.shape[0]):
        _measure_c(z, C, D, ip, fp, held, rows, sig, y)
        sig[ny + 1], sig[ny + 2], sig[ny + 3] = ref[k, 0], ref[k, 1], ref[k, 2]
        for i in range(m):
            pos[k, i] = sig[i]
            vel[k, i] = sig[m + i]
        u = _law_c(kind, par, state, diag, pick, sig, v)
        cmd[k] = u
        if not math.isfinite(u):
            return k + 1
        _step_plant_c(z, A, B, ip, held, u, scratch)
    steps: int = ref.shape[0]
    return steps


sweep_stretch = compiled(_sweep_stretch)
series = compiled(_series)
step_plant = compiled(_step_plant)

__all__ = ["sweep_stretch", "series", "step_plant", "ring_change", "IP", "FP"]
