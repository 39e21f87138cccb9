"""Fast exact sweeps of *linear* sampled loops (the thesis report's RE tables): a block source
for the sweep machine.

A lockstep loop of a linear plant and a linear law is the discrete system
x_{k+1} = A x_k + B r_k driven by the excitation r (the closed loop of
:func:`torsion.laws.closed_loop.sampled_loop`, excited at its injection point).
For one stepped-sine point r_j = a sin(w j dt) its samples are known in closed
form,

    x_j = A^j (x_0 - Im X) + Im(X z^j),   z = e^{j w dt},   X = (z I - A)^{-1} B a,

(A^j through the eigendecomposition), which is the same sequence the
sample-by-sample loop would produce, transients included, at any dt and at
O(window) cost instead of O(point). RE is only stable sampled at
dt ~ 2e-6 s (its 7.9 krad/s electromechanical mode), where a per-sample loop
would need millions of samples per point.

:func:`sweep_linear` feeds the *same* :class:`torsion.fr.sweep.SweepMachine` as
the analyzer node (its schedule, adaptive settling, lock-in estimator,
refinement and unwrap) the blocks of samples it asks for
(``SweepMachine(..., seekable=True)``: ``want()`` / ``feed_block()``); only the
samples a point's settled tests and its measurement window need are computed.
The divergence guard is not evaluated (the loop's poles say it directly: an
unstable loop is refused).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from torsion import lti
from torsion.fr.errors import EstimateError
from torsion.fr.plan import SweepPlan
from torsion.fr.sweep import SweepMachine, SweepResult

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

    def begin(self, w_rad_s: float, amp: float, dt_s: float) -> None:
        """Start a point of r_j = amp sin(w j dt) from the present state."""
        self._z = z = np.exp(1j * w_rad_s * dt_s)
        self._w_dt = w_rad_s * dt_s
        self._amp = amp
        self._X = X = lti.state_response(self.A, self.B * amp, z)[0]
        self._d0 = d0 = self.Vi @ (self.x - X.imag)
        self._ay, self._au = (self.cy @ self.V) * d0, (self.cu @ self.V) * d0
        self._py, self._pu = self.cy @ X, self.cu @ X

    def samples(self, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u, y) at the samples ``index`` (ascending) of the point begun (closed form: any subset of
        samples costs only its size)."""
        index = np.asarray(index, np.int64)
        u = np.empty(index.size)
        y = np.empty(index.size)
        use_u = bool(np.any(self.cu))
        logmag, ang = np.log(np.abs(self.lam) + 1e-300), np.angle(self.lam)
        amp, ay, au, py, pu = self._amp, self._ay, self._au, self._py, self._pu
        for a in range(0, index.size, _CHUNK):
            j = index[a:a + _CHUNK]
            # lambda^j as |lambda|^j e^{i j arg lambda} (cheaper and as exact as complex power)
            jm = j[:, None].astype(float)
            P = np.exp(jm * logmag[None, :]) * np.exp(1j * (jm * ang[None, :]))
            ph = self._w_dt * j
            zj = np.exp(1j * ph)
            r = amp * np.sin(ph)
            y[a:a + j.size] = (P @ ay).real + (py * zj).imag + self.dy * r
            u[a:a + j.size] = ((P @ au).real + (pu * zj).imag if use_u else 0.0) + self.du * r
        return u, y

    def end(self, total: int) -> None:
        """The state at the point's end, ``total`` samples after it began."""
        self.x = (self.V @ (np.power(self.lam, total) * self._d0)).real + (self._X * self._z ** total).imag


def loop_of(sl: Any, output: str = "position[0]") -> LinearLoop:
    """The response pair of a sampled closed loop (:func:`torsion.laws.closed_loop.sampled_loop`) as a
    LinearLoop: its injection's pair (:meth:`torsion.sim.Injection.pair`) taken on the loop's rows
    [state coefficients..., r coefficient] of the excitation, output, command and controller command."""
    n = sl.A.shape[0]
    def row(pr: Any) -> np.ndarray:
        return np.append(pr[0], pr[1])
    r = np.append(np.zeros(n), 1.0)
    inp, out = sl.injection.pair(r, row(sl.output_row(output)), row(sl.command_row), row(sl.controller_row))
    return LinearLoop(sl.A, sl.B, out[:n], cu=inp[:n], du=float(inp[n]), dy=float(out[n]))


def open_loop_with_weak_loop(model: Any, dt_s: float, loop: Any) -> LinearLoop:
    """Plant driven by u = r - kp th_a - kd th_a' (the analyzer's weak loop); ratio y/u."""
    from torsion.laws.closed_loop import sampled_loop
    return loop_of(sampled_loop(model, loop, dt_s, "plant_input"))


def reference_loop(model: Any, law: Any, dt_s: float, output: str = "position[0]") -> LinearLoop:
    """Closed loop of a linear law (torsion.laws) from reference.position r to the output; ratio y/r."""
    from torsion.laws.closed_loop import sampled_loop
    return loop_of(sampled_loop(model, law, dt_s, "reference"), output)


def sweep_linear(loop: LinearLoop, plan: SweepPlan, *, output_name: str = "position[0]",
                 on_event: Callable[[str, Any], None] | None = None) -> SweepResult:
    """The plan's stepped-sine sweep of a linear loop (see the module docstring); ``on_event(kind, event)``
    gets the machine's events as they come. The settled tests run compiled (torsion.kernel) unless
    compilation is off."""
    from torsion.kernel.jit import enabled
    if enabled():
        from torsion.kernel import compiled_loop
        compiled_loop()
    sweep = SweepMachine(plan, output_name=output_name, seekable=True)
    point = None
    while (b := sweep.want()) is not None:
        if b.k0 != point:
            point = b.k0
            loop.begin(b.spec.w_rad_s, b.spec.amplitude, b.spec.dt_s)
        u, y = loop.samples(b.index)
        sweep.feed_block(b, u, y)
        if b.closes:
            loop.end(b.spec.total_samples)
        if on_event is not None:
            for ev in sweep.pop_events():
                on_event(*ev)
    if on_event is not None:
        for ev in sweep.pop_events():
            on_event(*ev)
    assert sweep.result is not None, "want() returns None only once the sweep has ended"
    return sweep.result


__all__ = ["LinearLoop", "loop_of", "open_loop_with_weak_loop", "reference_loop", "sweep_linear"]
