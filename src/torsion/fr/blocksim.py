"""Fast exact sweeps of *linear* sampled loops (the thesis report's RE tables).

A lockstep loop of a linear plant and a linear law is the discrete system
x_{k+1} = A x_k + B r_k driven by the excitation r. For one stepped-sine
point r_j = a sin(w j dt) its samples are known in closed form,

    x_j = A^j (x_0 - Im X) + Im(X z^j),   z = e^{j w dt},   X = (z I - A)^{-1} B a,

(A^j through the eigendecomposition), which is the same sequence the
sample-by-sample loop would produce, transients included, at any dt and at
O(window) cost instead of O(point). RE is only stable sampled at
dt ~ 2e-6 s (its 7.9 krad/s electromechanical mode), where a per-sample loop
would need millions of samples per point.

:func:`sweep_linear` then runs the *same* plan, adaptive settling, lock-in
estimator (:func:`torsion.fr.lockin.estimate_point`) and refinement
(:func:`torsion.fr.refine.golden_search`) as :class:`torsion.fr.sweep.SweepMachine`;
the divergence guard is not evaluated (the loop's poles say it directly:
an unstable loop is refused).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from torsion.fr.errors import EstimateError
from torsion.fr.lockin import estimate_point, unwrap_deg
from torsion.fr.plan import PointSpec, SweepPlan
from torsion.fr.refine import candidates, golden_search
from torsion.fr.sweep import PointResult, SweepResult

_CHUNK = 400_000


class LinearLoop:
    """x+ = A x + B r; input signal u = cu x + du r, output y = cy x (+ dy r)."""

    def __init__(self, A: np.ndarray, B: np.ndarray, cy: np.ndarray, *, cu: np.ndarray | None = None,
                 du: float = 1.0, dy: float = 0.0) -> None:
        self.A = np.asarray(A, float)
        self.B = np.asarray(B, float).reshape(-1)
        n = self.A.shape[0]
        self.cy, self.dy = np.asarray(cy, float).reshape(n), float(dy)
        self.cu = np.zeros(n) if cu is None else np.asarray(cu, float).reshape(n)
        self.du = float(du)
        lam, V = np.linalg.eig(self.A)
        if np.max(np.abs(lam)) > 1.0 + 1e-9:
            raise EstimateError(f"the loop is unstable (largest |pole| {np.max(np.abs(lam)):.9g} > 1): a sweep "
                                "would be stopped by the guards at its first point")
        cond = np.linalg.cond(V)
        if not math.isfinite(cond) or cond > 1e12:
            raise EstimateError(f"loop matrix is (nearly) defective (eigenvector condition {cond:.3g})")
        self.lam, self.V, self.Vi = lam, V, np.linalg.inv(V)
        self.x = np.zeros(n)

    def run_point(self, w_rad_s: float, amp: float, dt_s: float, start: int, stop: int,
                  total: int, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """(u, y) at samples start, start + stride, .. < stop of a point of ``total`` samples; the
        state then advances to the point's end (closed form: any subset of samples costs only its size)."""
        n = self.A.shape[0]
        z = np.exp(1j * w_rad_s * dt_s)
        X = np.linalg.solve(z * np.eye(n) - self.A, self.B * amp)
        d0 = self.Vi @ (self.x - X.imag)
        ay, au = (self.cy @ self.V) * d0, (self.cu @ self.V) * d0
        py, pu = self.cy @ X, self.cu @ X
        count = len(range(start, stop, stride))
        u = np.empty(count)
        y = np.empty(count)
        use_u = bool(np.any(self.cu))
        logmag, ang = np.log(np.abs(self.lam) + 1e-300), np.angle(self.lam)
        for i0 in range(0, count, _CHUNK):
            j = start + stride * np.arange(i0, min(count, i0 + _CHUNK))
            # lambda^j as |lambda|^j e^{i j arg lambda} (cheaper and as exact as complex power)
            jm = j[:, None].astype(float)
            P = np.exp(jm * logmag[None, :]) * np.exp(1j * (jm * ang[None, :]))
            ph = w_rad_s * dt_s * j
            zj = np.exp(1j * ph)
            r = amp * np.sin(ph)
            y[i0:i0 + j.size] = (P @ ay).real + (py * zj).imag + self.dy * r
            u[i0:i0 + j.size] = ((P @ au).real + (pu * zj).imag if use_u else 0.0) + self.du * r
        self.x = (self.V @ (np.power(self.lam, total) * d0)).real + (X * z ** total).imag
        return u, y


def loop_of(sl, output: str = "position[0]") -> LinearLoop:
    """The response pair of a sampled closed loop (:func:`torsion.laws.closed_loop.sampled_loop`) as a
    LinearLoop: its injection's pair (:meth:`torsion.sim.Injection.pair`) taken on the loop's rows
    [state coefficients..., r coefficient] of the excitation, output, command and controller command."""
    n = sl.A.shape[0]
    row = lambda pr: np.append(pr[0], pr[1])  # noqa: E731
    r = np.append(np.zeros(n), 1.0)
    inp, out = sl.injection.pair(r, row(sl.output_row(output)), row(sl.command_row), row(sl.controller_row))
    return LinearLoop(sl.A, sl.B, out[:n], cu=inp[:n], du=float(inp[n]), dy=float(out[n]))


def open_loop_with_weak_loop(model, dt_s: float, loop) -> LinearLoop:
    """Plant driven by u = r - kp th_a - kd th_a' (the analyzer's weak loop); ratio y/u."""
    from torsion.laws.closed_loop import sampled_loop
    return loop_of(sampled_loop(model, loop, dt_s, "plant_input"))


def reference_loop(model, law, dt_s: float, output: str = "position[0]") -> LinearLoop:
    """Closed loop of a linear law (torsion.laws) from reference.position r to the output; ratio y/r."""
    from torsion.laws.closed_loop import sampled_loop
    return loop_of(sampled_loop(model, law, dt_s, "reference"), output)


def _change_at(loop: LinearLoop, spec: PointSpec, settle: int, period: int) -> float:
    """Relative change of G = Y/U between the two periods before sample ``settle`` of the point
    (least-squares fits as SweepMachine; on at most ~2000 samples per period, strided: the fit
    of a sinusoid plus offset is exact on any subset of its samples)."""
    x0 = loop.x.copy()
    stride = max(1, period // 2000)
    g = []
    for start in (settle - 2 * period, settle - period):
        u, y = loop.run_point(spec.w_rad_s, spec.amplitude, spec.dt_s, start, start + period, settle, stride)
        loop.x = x0
        t = (start + np.arange(0, period, stride)) * spec.dt_s
        M = np.column_stack([np.ones(t.size), np.cos(spec.w_rad_s * t), np.sin(spec.w_rad_s * t)])
        cu = np.linalg.lstsq(M, u, rcond=None)[0]
        cy = np.linalg.lstsq(M, y, rcond=None)[0]
        U, Y = complex(cu[1], -cu[2]), complex(cy[1], -cy[2])
        g.append(Y / U if U != 0 else complex("nan"))
    return abs(g[1] - g[0]) / abs(g[1]) if abs(g[1]) > 0 else math.inf


def _settle_samples(loop: LinearLoop, spec: PointSpec, plan: SweepPlan) -> int:
    """Adaptive settling as SweepMachine (extend by whole periods while the last two disagree by
    more than settle_tol, up to max_settle_s): period by period while cheap (identical to
    SweepMachine), then by doubling and bisection on the number of extra periods
    (the change decays with the transients; slow loops would otherwise cost one evaluation per period)."""
    period = max(1, int(round(2 * math.pi / (spec.w_rad_s * spec.dt_s))))
    settle = spec.settle_samples
    if plan.settle_tol <= 0 or settle < 2 * period:
        return settle
    n_max = max(0, int((plan.max_settle_s / spec.dt_s - settle) // period))

    def ok(n: int) -> bool:
        return _change_at(loop, spec, settle + n * period, period) <= plan.settle_tol

    # Period by period (exactly as SweepMachine) while that is cheap: 16 periods, or more when
    # periods are short (up to ~1e6 samples evaluated); beyond, doubling and bisection.
    n_lin = min(n_max, max(16, 500_000 // (2 * period)))
    for n in range(0, n_lin + 1):
        if ok(n):
            return settle + n * period
    if n_max <= n_lin:
        return settle + n_max * period
    lo, hi = n_lin, 2 * n_lin
    while hi < n_max and not ok(hi):
        lo, hi = hi, min(2 * hi, n_max)
    if hi >= n_max and not ok(n_max):
        return settle + n_max * period
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return settle + hi * period


def sweep_linear(loop: LinearLoop, plan: SweepPlan, *, output_name: str = "position[0]") -> SweepResult:
    """The plan's stepped-sine sweep of a linear loop (see the module docstring)."""
    results: list[PointResult] = []
    elapsed = 0

    def measure(spec: PointSpec, refined: bool) -> PointResult:
        nonlocal elapsed
        settle = _settle_samples(loop, spec, plan)
        spec = dataclasses.replace(spec, settle_samples=settle)
        u, y = loop.run_point(spec.w_rad_s, spec.amplitude, spec.dt_s, settle, spec.total_samples,
                              spec.total_samples)
        elapsed += spec.total_samples
        est = estimate_point(u, y, spec.w_rad_s, spec.dt_s, spec.periods)
        ref = (min(results, key=lambda r: abs(math.log(r.w_rad_s / spec.w_rad_s))).phase_deg if refined
               else (results[-1].phase_deg if results else None))
        ph = float(unwrap_deg(np.array([est.phase_deg]), start_branch_deg=ref)[0]) if ref is not None \
            else float(unwrap_deg(np.array([est.phase_deg]))[0])
        res = PointResult(spec=spec, estimate=est, phase_deg=ph, refined=refined)
        results.append(res)
        return res

    for spec in plan.points():
        measure(spec, False)
    base_n = len(results)
    extrema = {}
    if plan.refine:
        base = sorted(results, key=lambda r: r.w_rad_s)
        w = np.array([r.w_rad_s for r in base])
        g = np.array([r.gain_db for r in base])
        for kind, i in sorted(candidates(w, g, plan.refine_min_prominence_db).items()):
            gen = golden_search(kind, (w[i - 1], g[i - 1]), (w[i], g[i]), (w[i + 1], g[i + 1]), plan.refine_tol)
            try:
                wn = next(gen)
                while True:
                    r = measure(plan.point(len(results), wn, snap_tol=plan.refine_tol / 8), True)
                    wn = gen.send((r.w_rad_s, r.gain_db))
            except StopIteration as stop:
                extrema[kind] = stop.value
    pts = sorted(results, key=lambda r: r.w_rad_s)
    ph = unwrap_deg(np.array([r.estimate.phase_deg for r in pts]), start_branch_deg=pts[0].phase_deg)
    pts = [dataclasses.replace(r, phase_deg=float(v)) for r, v in zip(pts, ph)]
    _ = base_n
    return SweepResult(status="complete", reason="", failed_point_index=0, points=pts, peak=extrema.get("peak"),
                       dip=extrema.get("dip"), elapsed_s=elapsed * plan.dt_s)


__all__ = ["LinearLoop", "open_loop_with_weak_loop", "reference_loop", "sweep_linear"]
