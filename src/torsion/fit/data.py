"""A measured frequency response to fit: from a bag (recomputed as ``torsion bode`` does) or a ``bode.json``.

``bode.json`` keys read (as ``torsion bode`` writes them; anything else is ignored):

    points[].w_rad_s                 frequency, rad/s (required)
    points[].gain_db, phase_deg      measured response, dB and deg (null/NaN points are dropped)
    points[].coherence               0..1, optional (the analyzer's per-period coherence, or H1's)
    points[].quality | quality_db    fundamental-to-residual ratio, dB, optional
    dt_s                             sample period, s: the fitted model is sampled through a ZOH at dt_s
                                     (absent: the continuous model is fitted, and the report says so)
    input                            torque | voltage | duty (absent: --input, default torque)
    output                           swept output (absent: position[0])
    injection                        must be plant_input when present (a bode.json of a closed loop holds y/r only;
                                     a closed-loop sweep's bag is fitted: torsion.fit.closed_loop)
    units                            SI | oz-in (absent: --units, or the motor set's)

Each point's weight is 1/sigma with the relative uncertainty of its estimate

    sigma^2 = SIGMA_FLOOR^2 + (1 - coherence) / (coherence (P - 1))   (coherence of P >= 2 periods given)
    sigma^2 = SIGMA_FLOOR^2 + (1 - coherence) / coherence              (coherence, no period count)
    sigma^2 = SIGMA_FLOOR^2 + 10^(-quality_db/10)                      (only the quality given)

(dimensionless, relative to |G|; only the ratios between points matter: the
standard errors are scaled by the residuals, see torsion.fit.solve). The
coherence measures the scatter of the point's P per-period estimates about
their common ratio: (1 - c) / c is one period's relative variance (P - 1 degrees
of freedom), and the window's estimate averages P of them. The quality also
counts what does not bias the fundamental (harmonics, slow drift over a long
window: on the rig a 40-period window has a worse quality than a 6-period one,
and a better estimate), so it weights a point only where there is no coherence.

Points left out, each listed in ``left_out`` with its reason (the CLI prints them):

- at or above its source's Nyquist frequency pi/dt_s (a sampled response there is aliased);
- below the coherence floor COHERENCE_FLOOR (a point whose periods disagree that much is not a
  steady-state response of a linear plant: a host stall, a drive fault, a transient).

A bag of a closed-loop sweep with reference injection gives the plant as (Y/R) / (U/R), with the
known controller checked against the recorded command (:mod:`torsion.fit.closed_loop`); its points
are weighted and left out as these, with the coherence of the ratio.

Several sources (e.g. a low band and a high band, each swept at the period the rig achieved in
that run) keep their own sample period: ``group`` gives each point's source, ``group_dt_s`` the
sources' periods, and the model is sampled through each source's own ZOH.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from torsion.fit.errors import FitError
from torsion.model import INPUT_OF_MODE

#: relative uncertainty floor of a point (0.01 dB, 0.06 deg): no point is trusted beyond it.
SIGMA_FLOOR = 1e-3
#: a point whose coherence is below this is left out (see the module docstring)
COHERENCE_FLOOR = 0.5

@dataclasses.dataclass(frozen=True)
class FrequencyData:
    """Finite measured points, sorted by frequency."""

    w_rad_s: np.ndarray
    response: np.ndarray            # complex G(j w) as measured
    sigma: np.ndarray               # relative uncertainty per point (see the module docstring)
    coherence: np.ndarray           # NaN where not given
    dt_s: float | None              # one source: its sample period; several: the point-weighted mean
    input: str | None
    output: str
    units: str | None
    source: str
    dropped: int = 0                # non-finite points left out
    group: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, int))   # source index per point
    group_dt_s: tuple[float | None, ...] = ()       # each source's sample period, s
    group_source: tuple[str, ...] = ()
    left_out: tuple[dict[str, Any], ...] = ()       # points left out: source, w_rad_s, reason
    closed_loop: tuple[dict[str, Any], ...] = ()    # closed-loop sources: torsion.fit.closed_loop.summary

    def __post_init__(self) -> None:
        if self.group.size != self.w_rad_s.size:           # one source
            object.__setattr__(self, "group", np.zeros(self.w_rad_s.size, int))
            object.__setattr__(self, "group_dt_s", (self.dt_s,))
            object.__setattr__(self, "group_source", (self.source,))

    def groups(self) -> list[tuple[np.ndarray, float | None]]:
        """(point indices, sample period) of each source."""
        return [(np.flatnonzero(self.group == g), dt) for g, dt in enumerate(self.group_dt_s)]

    @property
    def gain_db(self) -> np.ndarray:
        g: np.ndarray = 20 * np.log10(np.abs(self.response))
        return g

    @property
    def phase_deg(self) -> np.ndarray:
        from torsion.fr.lockin import unwrap_deg
        return unwrap_deg(np.degrees(np.angle(self.response)))


def from_points(w: Any, gain_db: Any, phase_deg: Any, *, coherence: Any = None, quality_db: Any = None,
                periods: Any = None, dt_s: float | None = None, input: str | None = None, output: str = "position[0]",
                units: str | None = None, source: str = "points") -> FrequencyData:
    """Validate and weight raw points; every error names what is missing (see the module docstring)."""
    w = np.asarray([_num(v) for v in w], float)
    n = w.size
    if n == 0:
        raise FitError(f"{source}: no frequency points")
    g = np.asarray([_num(v) for v in gain_db], float)
    p = np.asarray([_num(v) for v in phase_deg], float)
    def column(values: Any) -> np.ndarray:
        return np.asarray([_num(v) for v in values], float) if values is not None else np.full(n, math.nan)
    coh, q, per = column(coherence), column(quality_db), column(periods)
    if not (g.size == p.size == coh.size == q.size == per.size == n):
        raise FitError(f"{source}: points have different numbers of w_rad_s, gain_db, phase_deg values")
    ok = np.isfinite(w) & (w > 0) & np.isfinite(g) & np.isfinite(p)
    if not ok.any():
        raise FitError(f"{source}: all {n} points have a non-finite w_rad_s, gain_db or phase_deg: nothing to fit")
    if dt_s is not None and not (math.isfinite(dt_s) and dt_s > 0):
        raise FitError(f"{source}: dt_s must be > 0 and finite, got {dt_s!r}")
    dropped = int(n - ok.sum())
    left: list[dict[str, Any]] = []
    if dt_s is not None:
        nyq = math.pi / dt_s
        for i in np.flatnonzero(ok & (w >= nyq)):
            left.append({"source": source, "w_rad_s": float(w[i]),
                         "reason": f"at or above Nyquist pi/dt_s = {nyq:.4g} rad/s (dt_s {dt_s:.6g} s)"})
        ok &= ~(w >= nyq)
    for i in np.flatnonzero(ok & (coh < COHERENCE_FLOOR)):
        left.append({"source": source, "w_rad_s": float(w[i]),
                     "reason": f"coherence {coh[i]:.3f} below the floor {COHERENCE_FLOOR:g}"
                               + (f" (quality {q[i]:.1f} dB)" if math.isfinite(q[i]) else "")})
    ok &= ~(coh < COHERENCE_FLOOR)
    # a source whose every point is left out adds none (the fit refuses too few points, counting these)
    order = np.argsort(w[ok], kind="stable")      # repeated frequencies are repeated measurements
    w, g, p, coh, q, per = (a[ok][order] for a in (w, g, p, coh, q, per))
    G = 10 ** (g / 20) * np.exp(1j * np.radians(p))
    c = np.clip(coh, 1e-6, 1.0)
    dof = np.where(np.isfinite(per) & (per >= 2), per - 1, 1.0)
    var = SIGMA_FLOOR ** 2 + np.where(np.isfinite(coh), (1 - c) / (c * dof),
                                      np.where(np.isfinite(q), 10 ** (-np.clip(q, -300, 300) / 10), 0.0))
    return FrequencyData(w, G, np.sqrt(var), coh, dt_s, input, output, units, source, dropped,
                         left_out=tuple(sorted(left, key=lambda d: d["w_rad_s"])))


def _num(v: Any) -> float:
    if v is None:
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def load(source: str | Path, *, controller: str | None = None) -> FrequencyData:
    """A bag folder / .mcap (recomputed from its raw signals) or a bode.json; ``controller``: the
    controller YAML of a closed-loop sweep (else the bag's run recipe's, see torsion.fit.closed_loop)."""
    path = Path(source)
    if path.is_dir() or path.suffix == ".mcap":
        return _from_bag(path, controller)
    if not path.is_file():
        raise FitError(f"{source}: no such bag folder or bode.json")
    try:
        doc = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise FitError(f"{source}: not a JSON file ({err})") from None
    return from_json(doc, source=str(source))


def merge(parts: list[FrequencyData]) -> FrequencyData:
    """Several measurements of one plant as one data set (e.g. a survey and a zoom on the resonances,
    or a low band with few periods and a high band with many): the same input, output and units; each
    source keeps its own sample period (the model is sampled through each one's ZOH)."""
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    for d in parts[1:]:
        for key in ("input", "output", "units"):
            a, b = getattr(first, key), getattr(d, key)
            if a and b and a != b:
                raise FitError(f"{d.source}: {key} {b!r} differs from {first.source}'s {a!r}: one fit takes one plant "
                               f"measured one way")
    dts = [x for d in parts for x in d.group_dt_s]
    if any(x is None for x in dts) and not all(x is None for x in dts):
        raise FitError("some sources give dt_s and some do not: cannot tell the sample period of the model")
    dt = None
    if dts[0] is not None:
        n = np.array([d.w_rad_s.size for d in parts], float)
        dt = float(np.sum(n * np.array([d.dt_s for d in parts])) / n.sum())
    def cat(k: str) -> np.ndarray:
        return np.concatenate([getattr(d, k) for d in parts])
    offsets = np.cumsum([0] + [len(d.group_dt_s) for d in parts])
    group = np.concatenate([d.group + off for d, off in zip(parts, offsets)])
    w = cat("w_rad_s")
    order = np.argsort(w, kind="stable")
    def pick(k: str) -> Any:
        return next((getattr(d, k) for d in parts if getattr(d, k)), None)
    return FrequencyData(w[order], cat("response")[order], cat("sigma")[order], cat("coherence")[order], dt,
                         pick("input"), first.output, pick("units"), " + ".join(d.source for d in parts),
                         sum(d.dropped for d in parts), group=group[order], group_dt_s=tuple(dts),
                         group_source=tuple(x for d in parts for x in d.group_source),
                         left_out=tuple(sorted((x for d in parts for x in d.left_out), key=lambda x: x["w_rad_s"])),
                         closed_loop=tuple(x for d in parts for x in d.closed_loop))


def from_json(doc: Any, *, source: str = "bode.json") -> FrequencyData:
    if not isinstance(doc, dict) or not isinstance(doc.get("points"), list):
        raise FitError(f"{source}: no 'points' list (a bode.json as torsion bode writes it)")
    pts = doc["points"]
    for i, pt in enumerate(pts):
        if not isinstance(pt, dict) or "w_rad_s" not in pt:
            raise FitError(f"{source}: points[{i}] has no w_rad_s")
        for key in ("gain_db", "phase_deg"):
            if key not in pt:
                raise FitError(f"{source}: points[{i}] has no {key}")
    inj = doc.get("injection")
    if inj not in (None, "plant_input"):
        raise FitError(f"{source}: injection is {inj!r}: a fit needs the plant's own response (injection plant_input), "
                       f"not a closed loop (a closed-loop sweep's bag holds y, u and r: fit the bag)")
    qual = [pt.get("quality", pt.get("quality_db")) for pt in pts]
    dt = doc.get("dt_s")
    return from_points([pt["w_rad_s"] for pt in pts], [pt["gain_db"] for pt in pts], [pt["phase_deg"] for pt in pts],
                       coherence=[pt.get("coherence") for pt in pts], quality_db=qual,
                       periods=[pt.get("periods") for pt in pts],
                       dt_s=None if dt is None else _num(dt), input=doc.get("input"),
                       output=doc.get("output") or "position[0]", units=doc.get("units"), source=source)


def _from_bag(path: Path, controller: str | None = None) -> FrequencyData:
    """A sweep's bag recomputed from its raw signals: an open-loop sweep (plant_input) gives the plant's
    response; a closed-loop sweep with reference injection gives it through
    :mod:`torsion.fit.closed_loop` (y and u each against r, the known controller checked)."""
    from torsion.bag import Bag
    from torsion.fit import closed_loop as cl
    from torsion.fr.errors import EstimateError
    from torsion.fr.offline import read_bag_signals, recompute, state_field
    from torsion.sim.injection import BY_CODE, PLANT_INPUT
    bag = Bag(path)
    topics = {t.lstrip("/"): t for t in bag.topics()}

    def first(topic: str) -> Any:     # the first message only: units, mode, injection do not change within a run
        return next(iter(bag.messages(topics[topic])), None) if topic in topics else None
    ex, st, cm = first("excitation"), first("state"), first("command")
    inj = BY_CODE.get(int(ex.message.injection), PLANT_INPUT) if ex is not None else PLANT_INPUT
    if inj.loop_gain:
        raise FitError(f"{path}: the sweep injects at {inj.name} (the loop gain): a fit needs the plant's own "
                       f"response (plant_input), or a closed loop swept at its reference")
    ctl = cl.load_controller(str(path), bag.metadata, controller) if inj.drives_reference else None
    if ctl is not None and cm is None:
        raise FitError(f"{path}: a closed-loop sweep without the Command topic: the plant is y/r over u/r, and u "
                       f"was not recorded")
    try:
        exc, cmd, sts = read_bag_signals(path, state_fields=ctl.measured_inputs if ctl else (), command=ctl is not None)
        signals: dict[str, dict[int, float]] = {}
        if ctl is not None:
            signals[cl.COMMAND] = dict(zip(np.asarray(cmd["state_index"], np.int64).tolist(),
                                           np.asarray(cmd["value"], float).tolist()))
            ks = np.asarray(sts["sample_index"], np.int64).tolist()
            for name in ctl.measured_inputs:
                signals[name] = dict(zip(ks, np.asarray(sts[state_field(name)], float).tolist()))
        res = recompute(exc, cmd, sts, signals=signals)
    except EstimateError as err:
        raise FitError(f"{path}: {err}") from None
    units = str(st.message.units) if st is not None and st.message.units else None
    mode = INPUT_OF_MODE.get(int(cm.message.mode)) if cm is not None else None
    pts = res["points"]
    if ctl is None:
        return from_points([p["w_rad_s"] for p in pts], [p["gain_db"] for p in pts], [p["phase_deg"] for p in pts],
                           coherence=[p.get("coherence") for p in pts], quality_db=[p.get("quality_db") for p in pts],
                           periods=[p.get("periods") for p in pts], dt_s=res["dt_s"], input=mode,
                           output=res["output"], units=units or None, source=str(path))
    if mode is not None and ctl.law.mode != mode:
        raise FitError(f"{path}: the controller from {ctl.origin} commands {ctl.law.mode}, the bag's commands are "
                       f"{mode}: it is not the controller that ran")
    cp = cl.plant_points(pts, ctl.measured_inputs)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain_db, phase_deg = 20 * np.log10(np.abs(cp["plant"])), np.degrees(np.angle(cp["plant"]))
    data = from_points(cp["w_rad_s"], gain_db, phase_deg, coherence=cp["coherence"], quality_db=cp["quality_db"],
                       periods=cp["periods"], dt_s=res["dt_s"], input=mode, output=res["output"],
                       units=units or None, source=str(path))
    used = (cp["w_rad_s"] < math.pi / res["dt_s"]) & ~(cp["coherence"] < COHERENCE_FLOOR) & np.isfinite(gain_db)
    check = cl.check_controller(ctl.law, cp["w_rad_s"], res["dt_s"], cp["u_r"],
                                {n: cp[n] for n in ctl.measured_inputs}, used)
    info = cl.summary(ctl, cp, check, str(path))
    if not check.passed:
        c = info["check"]
        raise FitError(f"{path}: the command does not match the controller from {ctl.origin} (law {ctl.law.name}): "
                       f"{c['max_gain_db']:+.2f} dB at {c['max_gain_w_rad_s']:.4g} rad/s, {c['max_phase_deg']:+.1f} "
                       f"deg at {c['max_phase_w_rad_s']:.4g} rad/s (tolerance {cl.CHECK_TOLERANCE_DB:g} dB / "
                       f"{cl.CHECK_TOLERANCE_DEG:g} deg): it is not the controller that ran; pass the one that did "
                       f"with --controller FILE")
    return dataclasses.replace(data, closed_loop=(info,))


__all__ = ["FrequencyData", "from_points", "from_json", "load", "merge", "SIGMA_FLOOR", "COHERENCE_FLOOR"]
