"""Weighted nonlinear least squares of a chain model on a measured frequency response.

Residual of point i (both parts dimensionless):

    r_i = ln(G_model(w_i) / G_i) / sigma_i = [ln-gain error, phase error (rad, wrapped)] / sigma_i

with G_model the sampled response of :mod:`torsion.fit.response` (ZOH at the
data's dt_s, the drive pole and delay when fitted) and sigma_i from the
coherence / quality (:mod:`torsion.fit.data`). The solver is
``scipy.optimize.least_squares`` (trust-region reflective, bounds keep inertias,
stiffnesses, the pole and the electrics > 0, dampings >= 0 and the delay in
[0, 2 pi / w_max]: beyond a turn of phase at the top frequency a delay is ambiguous),
over the free parameters divided by their starting values. A second pass
reweights the gain and phase parts by their own residual scatter (a feasible
generalized least squares: e.g. 0.1 dB of gain noise beside 1 deg of phase noise).

Standard errors: cov = s^2 (J^T J)^-1 with J the weighted residuals' Jacobian at
the solution and s^2 = sum r^2 / (2 N - p) (the residuals set the scale). A
parameter combination the response does not depend on (a singular value of J
below 1e-5 of the largest, at the start or at the solution) is refused, naming
the parameters that move together.

The fit runs with BLAS limited to one thread (threadpoolctl): its matrices are
tiny, and on a loaded 2-core machine OpenBLAS threads made it ~10x slower.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any, cast

import numpy as np
import scipy.optimize
from threadpoolctl import threadpool_limits

from torsion.fit import initial
from torsion.fit.data import FrequencyData
from torsion.fit.errors import FitError
from torsion.fit.response import sampled_response
from torsion.fit.space import DELAY, Space
from torsion.model import ChainModel
from torsion.params import DriveParams, from_mapping, to_mapping

#: relative singular value below which a direction in parameter space is not identifiable
RANK_TOL = 1e-5
#: a standard error above this fraction of the value: "poorly determined" in the report
POOR_REL_STD = 0.5
#: a combination of parameters (relative changes) whose standard error exceeds this fraction and that
#: moves two or more of them: the data do not separate them (see :func:`entangled`)
UNSEPARATED_REL_STD = 0.1
_POSITIVE_FLOOR = 1e-9      # lower bound of positive parameters, relative to their starting value


@dataclasses.dataclass
class FitResult:
    space: Space
    units: str
    values: dict[str, float]          # every parameter of the structure
    std: dict[str, float | None]      # None: held fixed
    free: tuple[str, ...]
    initial: dict[str, float]
    converged: bool
    message: str
    nfev: int
    data: FrequencyData
    residual_gain_db_rms: float
    residual_phase_deg_rms: float
    poorly_determined: tuple[str, ...] = ()
    cov: np.ndarray | None = None     # covariance of the free parameters (physical units, order of ``free``)
    not_separated: tuple[dict[str, Any], ...] = ()   # see :func:`entangled`

    def std_of(self, figure: Callable[[dict[str, float]], float]) -> float:
        """Standard error of ``figure(values) -> float`` (e.g. w_r of the fitted set), by the delta method."""
        if self.cov is None or not self.free:
            return math.nan
        f0 = figure(self.values)
        g = np.empty(len(self.free))
        for i, k in enumerate(self.free):
            h = 1e-6 * (abs(self.values[k]) or math.sqrt(self.cov[i, i]) or 1e-12)
            g[i] = (figure({**self.values, k: self.values[k] + h}) - f0) / h
        return float(math.sqrt(max(g @ self.cov @ g, 0.0)))

    def w_ar_w_r(self, values: Mapping[str, float] | None = None) -> tuple[float, float]:
        """Lowest antiresonance and resonance of the mechanics (undamped), rad/s."""
        mdl = ChainModel(self.space.drive_params(values or self.values, self.units))
        lam = np.linalg.eigvals(np.linalg.solve(mdl.J[1:, 1:], mdl.K[1:, 1:])).real
        return float(np.sqrt(np.min(lam))), float(mdl.modal_frequencies_rad_s()[1])

    @property
    def drive_params(self) -> DriveParams:
        """The fitted parameter set, validated as a parameter file is."""
        return from_mapping(self.mapping())

    def mapping(self) -> dict[str, Any]:
        """The parameter YAML mapping (units as the data's), with ``delay_s`` when fitted."""
        out = to_mapping(self.space.drive_params(self.values, self.units, name="fit"))
        if self.space.delay:
            out["delay_s"] = self.values[DELAY]       # also when it is 0 (fitted)
        return out

    def model(self, input: str | None = None) -> ChainModel:
        return ChainModel(self.space.drive_params(self.values, self.units), input or self.space.input)

    def predict(self, w: np.ndarray, dt_s: float | None = None) -> np.ndarray:
        """The fitted model at w, sampled at dt_s (default: the data's, the sources' mean period)."""
        return predict(self.space, self.values, self.units, w, dt_s or self.data.dt_s, self.data.output)

    def predict_points(self) -> np.ndarray:
        """The fitted model at the data's points (each source's own ZOH)."""
        return predict_data(self.space, self.values, self.units, self.data)

    @property
    def modal_frequencies_rad_s(self) -> np.ndarray:
        return ChainModel(self.space.drive_params(self.values, self.units)).modal_frequencies_rad_s()

    @property
    def antiresonances_rad_s(self) -> np.ndarray:
        """Undamped antiresonances of the collocated response: the chain with inertia 1 held."""
        mdl = ChainModel(self.space.drive_params(self.values, self.units))
        lam = np.linalg.eigvals(np.linalg.solve(mdl.J[1:, 1:], mdl.K[1:, 1:])).real
        out: np.ndarray = np.sqrt(np.sort(np.clip(lam, 0.0, None)))
        return out


def predict(space: Space, values: Mapping[str, float], units: str, w: np.ndarray, dt_s: float | None,
            output: str = "position[0]") -> np.ndarray:
    return sampled_response(ChainModel(space.drive_params(values, units), space.input), w, dt_s, output=output)


def predict_data(space: Space, values: Mapping[str, float], units: str, data: FrequencyData) -> np.ndarray:
    """The model at the data's points, each source's through its own ZOH period."""
    mdl = ChainModel(space.drive_params(values, units), space.input)
    out = np.empty(data.w_rad_s.size, complex)
    for idx, dt in data.groups():
        out[idx] = sampled_response(mdl, data.w_rad_s[idx], dt, output=data.output)
    return out


class Problem:
    """The weighted residuals of one data set and one structure, over the free parameters."""

    def __init__(self, data: FrequencyData, space: Space, units: str, fixed: Mapping[str, float],
                 free: tuple[str, ...]) -> None:
        self.data, self.space, self.units, self.fixed, self.free = data, space, units, dict(fixed), free
        self.scale = np.ones(len(free))
        self.part_scale = (1.0, 1.0)      # gain, phase residual scatter (second pass)

    def values(self, x: np.ndarray) -> dict[str, float]:
        v = dict(self.fixed)
        v.update({n: float(xi * s) for n, xi, s in zip(self.free, x, self.scale)})
        return v

    def residual_of(self, v: Mapping[str, float]) -> np.ndarray:
        d = self.data
        with np.errstate(all="ignore"):
            e = np.log(predict_data(self.space, v, self.units, d) / d.response)
        r = np.concatenate([e.real / (d.sigma * self.part_scale[0]), e.imag / (d.sigma * self.part_scale[1])])
        return np.where(np.isfinite(r), r, 1e6)

    def residual(self, x: np.ndarray) -> np.ndarray:
        return self.residual_of(self.values(x))

    def cost(self, v: Mapping[str, float]) -> float:
        r = self.residual_of(v)
        return float(0.5 * r @ r)


def fit(data: FrequencyData, space: Space, *, units: str, fixed: Mapping[str, float] | None = None,
        free_extra: tuple[str, ...] = (), max_nfev: int = 4000) -> FitResult:
    """Fit ``space`` to ``data``: the mechanics (and the drive pole / delay when the space has them)
    are free unless in ``fixed``; the motor electrics are held at their ``fixed`` values (which must
    all be given), except those named in ``free_extra``, which start there."""
    with threadpool_limits(1):
        return _fit(data, space, units=units, fixed=fixed, free_extra=free_extra, max_nfev=max_nfev)


def _fit(data: FrequencyData, space: Space, *, units: str, fixed: Mapping[str, float] | None,
         free_extra: tuple[str, ...], max_nfev: int) -> FitResult:
    fixed = {space.canonical(k): float(v) for k, v in (fixed or {}).items()}
    extra = tuple(space.canonical(n) for n in free_extra)
    free = tuple(n for n in space.mechanics + ((space.pole,) if space.drive_pole else ())
                 + ((DELAY,) if space.delay else ())
                 if n not in fixed) + tuple(dict.fromkeys(extra))
    missing = [n for n in space.electrics if n not in fixed]
    if missing:
        raise FitError(f"input {space.input!r}: the motor electrics must be given (motor set or --fix; a freed one "
                       f"starts from its value there): {', '.join(missing)} missing")
    n = data.w_rad_s.size
    if n < len(free):
        why = (f" ({len(data.left_out)} left out: at or above Nyquist or below the coherence floor; "
               f"{data.dropped} non-finite)" if data.left_out or data.dropped else "")
        raise FitError(f"too few points: {n} point(s){why} for {len(free)} free parameters "
                       f"({', '.join(free)}); need at least {len(free)}")
    if data.output not in ("position[0]", "velocity[0]"):
        raise FitError(f"output {data.output!r}: the fit takes the actuator's collocated response (position[0])")
    prob = Problem(data, space, units, {k: v for k, v in fixed.items() if k not in free}, free)
    v0 = start_values(prob, {k: fixed[k] for k in extra})
    prob.fixed = {k: v for k, v in v0.items() if k not in free}
    typical = {DELAY: data.dt_s or 1e-3}          # the scale of a parameter that starts at 0
    prob.scale = np.array([abs(v0[k]) or typical.get(k, 1e-6) for k in free])
    x0 = np.array([v0[k] for k in free]) / prob.scale
    lb = np.array([0.0 if _nonneg(space, k) else _POSITIVE_FLOOR for k in free])
    ub = np.array([max_delay_s(data) / prob.scale[i] if k == DELAY else np.inf for i, k in enumerate(free)])
    _check_rank(scipy.optimize.approx_fprime(x0, prob.residual, 1e-6), free, "at the starting values")
    res = scipy.optimize.least_squares(prob.residual, x0, bounds=(lb, ub), method="trf", x_scale="jac",
                                       max_nfev=max_nfev, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    nfev = res.nfev
    if res.status > 0:
        r = res.fun
        ng = data.w_rad_s.size
        prob.part_scale = (max(float(np.sqrt(np.mean(r[:ng] ** 2))), 1e-9),
                           max(float(np.sqrt(np.mean(r[ng:] ** 2))), 1e-9))
        res = scipy.optimize.least_squares(prob.residual, res.x, bounds=(lb, ub), method="trf", x_scale="jac",
                                           max_nfev=max_nfev, xtol=1e-12, ftol=1e-12, gtol=1e-12)
        nfev += res.nfev
    if res.status <= 0:
        raise FitError(f"the fit did not converge ({res.message.rstrip('.')} after {nfev} evaluations): "
                       "the band may lack "
                       f"the features of the structure, or some parameters are poorly determined (--fix them)")
    jac = cast(np.ndarray, res.jac)  # jac_sparsity not given: a dense Jacobian
    _check_rank(jac, free, "at the solution")
    values = prob.values(res.x)
    _check_features_in_band(space, values, units, data)
    dof = max(2 * n - len(free), 1)
    s2 = float(res.fun @ res.fun) / dof
    cov = np.linalg.pinv(jac.T @ jac) * s2
    std_x = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    std: dict[str, float | None] = dict.fromkeys(space.names)
    std.update({k: float(sx * s) for k, sx, s in zip(free, std_x, prob.scale)})
    e = np.log(predict_data(space, values, units, data) / data.response)
    poor = tuple(k for k in free if (sk := std[k]) is not None and sk > POOR_REL_STD * abs(values[k]))
    cov_phys = cov * np.outer(prob.scale, prob.scale)
    return FitResult(space=space, units=units, values=values, std=std, free=free, initial=v0,
                     converged=bool(res.success), message=str(res.message), nfev=nfev, data=data,
                     residual_gain_db_rms=float(np.sqrt(np.mean((e.real * 20 / math.log(10)) ** 2))),
                     residual_phase_deg_rms=float(np.sqrt(np.mean(np.degrees(e.imag) ** 2))), poorly_determined=poor,
                     cov=cov_phys, not_separated=entangled(cov_phys, free, values))


def entangled(cov: np.ndarray, free: tuple[str, ...], values: Mapping[str, float]) -> tuple[dict[str, Any], ...]:
    """The parameter combinations the data do not separate, from the fit's covariance.

    In relative terms (cov_ij / (v_i v_j), a parameter's change as a fraction of its value) each
    eigenvector of the covariance is a combination of the parameters with the eigenvalue its variance.
    A combination known no better than UNSEPARATED_REL_STD that moves two or more parameters
    (components >= 0.3 of its largest) is one the data do not separate: the parameters in it trade
    off against each other along it. Each: ``parameters``, ``rel_std`` (the combination's relative
    standard error), ``max_correlation`` (between its parameters). A single parameter alone in such
    a direction is "poorly determined" instead (its own standard error is large).
    """
    v = np.array([values[k] for k in free], float)
    if v.size < 2 or not np.all(v != 0):
        return ()
    crel = cov / np.outer(v, v)
    lam, vec = np.linalg.eigh((crel + crel.T) / 2)
    d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    R = cov / np.outer(d, d)
    out = []
    for k in np.flatnonzero(np.sqrt(np.clip(lam, 0.0, None)) > UNSEPARATED_REL_STD):
        u = vec[:, k] / np.max(np.abs(vec[:, k]))
        idx = [int(i) for i in np.argsort(-np.abs(u)) if abs(u[i]) >= 0.3]
        if len(idx) < 2:
            continue
        sub = np.abs(R[np.ix_(idx, idx)] - np.eye(len(idx)))
        out.append({"parameters": [free[i] for i in idx], "rel_std": float(math.sqrt(lam[k])),
                    "max_correlation": float(sub.max())})
    return tuple(out)


def _check_features_in_band(space: Space, values: Mapping[str, float], units: str, data: FrequencyData) -> None:
    """The fitted antiresonances and resonances must lie where the data are (within a factor 1.5 of the
    band): a fit that moved one outside has no data holding it."""
    mdl = ChainModel(space.drive_params(values, units))
    lam = np.linalg.eigvals(np.linalg.solve(mdl.J[1:, 1:], mdl.K[1:, 1:])).real
    lo, hi = data.w_rad_s[0] / 1.5, data.w_rad_s[-1] * 1.5
    for kind, ws in (("antiresonance", np.sqrt(np.sort(np.clip(lam, 0, None)))),
                     ("resonance", mdl.modal_frequencies_rad_s()[1:])):
        out = [w for w in ws if not lo <= w <= hi]
        if out:
            raise FitError(f"the fit put a{'n' if kind[0] == 'a' else ''} {kind} at {out[0]:.4g} rad/s, "
                           "outside the band "
                           f"{data.w_rad_s[0]:.4g}..{data.w_rad_s[-1]:.4g} rad/s: the data do not hold it (too noisy, "
                           f"or the structure does not fit them)")


def max_delay_s(data: FrequencyData) -> float:
    """The largest delay a fit considers: one turn of phase at the top frequency (beyond it the
    data cannot tell a delay from one a whole turn shorter)."""
    return 2 * math.pi / float(data.w_rad_s[-1])


def _nonneg(space: Space, name: str) -> bool:
    return space.is_damping(name) or name in (DELAY, "motor.back_emf")


def _check_rank(jac: np.ndarray, free: tuple[str, ...], where: str) -> None:
    if not np.all(np.isfinite(jac)):
        raise FitError(f"the model's response is not finite {where}: cannot fit")
    colnorm = np.linalg.norm(jac, axis=0)
    dead = [free[i] for i in np.flatnonzero(colnorm == 0)]
    if dead:
        raise FitError(f"the response does not depend on {', '.join(dead)} {where}: fix it with --fix NAME=VALUE")
    _, s, vt = np.linalg.svd(jac / colnorm, full_matrices=False)
    if s[-1] < RANK_TOL * s[0]:
        v = vt[-1] / colnorm                  # the direction in relative parameter changes
        v = v / np.max(np.abs(v))
        names = [free[i] for i in np.argsort(-np.abs(v)) if abs(v[i]) > 0.2]
        raise FitError(f"the data cannot separate {', '.join(names)} (they change the response together, {where}): "
                       f"fix one of them with --fix NAME=VALUE")


def start_values(prob: Problem, given: Mapping[str, float] | None = None) -> dict[str, float]:
    """Starting values (torsion.fit.initial): closed form from the measured features, scans of the
    coupler damping ratio and the drive pole, delay from the phase slope; fixed values (and the
    ``given`` starting values of freed electrics) kept."""
    d, space = prob.data, prob.space
    band = f"{d.w_rad_s[0]:.4g}..{d.w_rad_s[-1]:.4g} rad/s"
    user = {**prob.fixed, **(given or {})}
    if space.drive_pole and space.pole not in user:
        hi = 10 * d.w_rad_s[-1] if d.dt_s is None else min(10 * d.w_rad_s[-1], 0.9 * math.pi / d.dt_s)
        poles = list(np.logspace(math.log10(d.w_rad_s[0] / 3), math.log10(hi), 16))
    else:
        poles = [user.get(space.pole)]
    best, best_cost, last_err = None, math.inf, None
    for pole in poles:
        v = dict(user)
        if pole is not None:
            v[space.pole] = pole
        if space.delay:
            v.setdefault(DELAY, 0.0)
        try:
            for _ in range(2 if space.delay and DELAY not in user else 1):
                gm = initial.torque_equivalent(d.w_rad_s, d.response, v, space.input, d.dt_s)
                mech, _, _ = initial.mechanics(d.w_rad_s, gm, space.m, band)
                v.update({k: x for k, x in mech.items() if k not in user})
                cands = [initial.coupler_damping(v, space.m, z) for z in initial._ZETA_GRID]
                cands = [{**c, **user} for c in cands]
                costs = [prob.cost(c) for c in cands]
                v = cands[int(np.argmin(costs))]
                if space.delay and DELAY not in user:
                    g_mod = predict_data(space, v, prob.units, d)
                    slope = initial.phase_slope_delay(d.w_rad_s, d.response, g_mod, d.sigma)
                    v[DELAY] = float(np.clip(v[DELAY] + slope,
                                             0.0, 0.5 * max_delay_s(d)))
        except FitError as err:
            last_err = err
            continue
        c = prob.cost(v)
        if c < best_cost:
            best, best_cost = v, c
    if best is None:
        raise last_err if last_err is not None else FitError("no starting values found")
    return best


__all__ = ["fit", "FitResult", "Problem", "predict", "predict_data", "start_values", "entangled", "RANK_TOL"]
