"""Recompute a stepped-sine sweep from recorded raw signals (a bag), ROS-free.

Inputs are the per-sample signals the analyzer and the plant publish:
``excitation`` (torsion_msgs/Excitation: sample_index, injection, point_index,
w_rad_s, amplitude, value, measuring), ``command`` (torsion_msgs/Command:
state_index, value) and ``state`` (torsion_msgs/State: sample_index, dt_s,
and the output). For every point the samples flagged ``measuring`` form the
window (a whole number of periods by construction) and the same
:func:`torsion.fr.lockin.estimate_point` as the analyzer runs on the pair of
the run's injection point, :meth:`torsion.sim.Injection.recorded_pair` (plant
input: command and output; reference: excitation and output; controller
output: command and excitation - command, minus the controller's command).

A run with timebase ``stamps`` (the analyzer sets Excitation header.frame_id to
"timebase=stamps"; a State dt_s that varies is taken as the same sign) is
recomputed with :func:`torsion.fr.lockin.estimate_point_t` at the recorded header
stamps of the window's samples (the window is P periods in seconds, not a whole
number of samples); a window with up to 5 % of its samples missing from the
recording is still estimated (the count is reported in the point).

A chirp survey (Excitation header.frame_id "excitation=chirp ...", which names the
chirp) is recomputed by :func:`recompute_chirp`: the same H1 over its measured
sweeps, one point per DFT bin, on the same injection pair.

``signals`` (stepped sine): further recorded signals, sample index -> value (e.g. the command and the
State's velocity of a closed-loop sweep with reference injection), each estimated by the same
estimator against the same response input over the same window: a point's ``signals[name]`` is
``{"response", "coherence", "quality_db"}`` of that signal over the input (closed-loop identification,
:mod:`torsion.fit.closed_loop`, takes y/r and u/r from one window).
"""
from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from torsion.fr.broadband import h1_estimate
from torsion.fr.chirp import CHIRP_MARK, ChirpPlan, chirp_result
from torsion.fr.errors import EstimateError
from torsion.fr.lockin import estimate_point, estimate_point_t, unwrap_deg
from torsion.fr.refine import locate
from torsion.fr.windows import gap_limit_s
from torsion.sim.injection import BY_CODE, PLANT_INPUT, Injection
from torsion.sim.injection import injection as injection_point

if TYPE_CHECKING:
    from torsion.fr.simulate import Recording

#: Excitation.injection constants -> plan injection names.
INJECTION_NAMES = {code: inj.name for code, inj in BY_CODE.items()}
#: plant-model output name -> State field path.
STATE_FIELDS = {"current": "motor_current", "torque": "torque"}
#: Excitation header.frame_id of a stamp-timebase run.
STAMPS_MARK = "timebase=stamps"
#: stamps: largest fraction of a window's samples that may be missing from the recording.
MAX_MISSING_FRACTION = 0.05


def state_field(output: str) -> str:
    return STATE_FIELDS.get(output, output)


def recompute(excitation: dict[str, np.ndarray], command: dict[str, np.ndarray], state: dict[str, np.ndarray],
              *, output: str = "position[0]", min_prominence_db: float = 3.0,
              signals: Mapping[str, Mapping[int, float]] | None = None) -> dict[str, Any]:
    """Points (sorted by w) and located extrema from raw per-sample arrays (``signals``: see the module
    docstring)."""
    signals = signals or {}
    ek = np.asarray(excitation["sample_index"], np.int64)
    if ek.size == 0:
        raise EstimateError("no excitation samples recorded")
    inj = BY_CODE.get(int(np.asarray(excitation["injection"])[0]), PLANT_INPUT)
    frames = excitation.get("header.frame_id")
    if frames is not None and len(frames) and str(np.asarray(frames)[0]).startswith(CHIRP_MARK):
        if signals:
            raise EstimateError("chirp run: further signals are recomputed for stepped sines only")
        return recompute_chirp(excitation, command, state, output=output, injection=inj.name)
    sk = np.asarray(state["sample_index"], np.int64)
    yv = np.asarray(state[state_field(output)], float)
    dts = np.asarray(state.get("dt_s", []), float)
    dts = dts[np.isfinite(dts) & (dts > 0)]
    if dts.size == 0:
        raise EstimateError("no State dt_s recorded: cannot tell the sample period")
    dt = float(np.median(dts))
    frames = excitation.get("header.frame_id")
    stamps = (frames is not None and any(str(f) == STAMPS_MARK for f in np.asarray(frames).tolist())) \
        or (dts.size > 2 and float(dts.max() - dts.min()) > 1e-6 * dt)
    if stamps and "header.stamp" not in excitation:
        raise EstimateError("a stamp-timebase run needs the Excitation header stamps")
    t_exc = np.asarray(excitation.get("header.stamp", np.zeros(ek.size)), np.int64)
    y_of = dict(zip(sk.tolist(), yv.tolist()))
    cmd_of = dict(zip(np.asarray(command["state_index"], np.int64).tolist(),
                      np.asarray(command["value"], float).tolist())) if command else {}
    meas = np.asarray(excitation["measuring"], bool)
    pidx = np.asarray(excitation["point_index"], np.int64)
    w_all = np.asarray(excitation["w_rad_s"], float)
    val = np.asarray(excitation["value"], float)
    amp = np.asarray(excitation["amplitude"], float)
    points: list[dict[str, Any]] = []
    skipped: list[dict[str, Any]] = []
    pt: dict[str, Any]
    for p in np.unique(pidx[meas]):
        sel = _last_window(np.flatnonzero(pidx == p), ek, meas)
        ks = ek[sel]
        w = float(w_all[sel[0]])
        gaps = int(np.sum(np.diff(ks) - 1)) if ks.size > 1 else 0
        missing = [int(k) for k in ks if k not in y_of or (inj.uses_command and k not in cmd_of)
                   or any(k not in x for x in signals.values())]
        if stamps:
            pt = _stamp_point(int(p), w, ks, sel, missing, y_of, cmd_of, val, amp, t_exc, inj, signals)
            (points if "gain_db" in pt else skipped).append(pt)
            continue
        if gaps or missing:
            # A lossy recording (a recorder that fell behind): the window is not whole, so the
            # point cannot be recomputed exactly; say so rather than estimate from a broken window.
            skipped.append({"point_index": int(p), "w_rad_s": w, "missing_excitation_samples": gaps,
                            "samples_without_state_or_command": len(missing)})
            continue
        u, y = _io_signals(inj, ks, val[sel], y_of, cmd_of)
        periods_f = ks.size * w * dt / (2 * math.pi)
        periods = int(round(periods_f))
        if periods < 1 or abs(periods_f - periods) > 1e-6 * max(1.0, periods):
            if int(p) == int(pidx[meas].max()):
                # the recording ends inside this window (a killed recorder, a repaired bag): skip it
                skipped.append({"point_index": int(p), "w_rad_s": w, "cut_short_periods": round(periods_f, 6)})
                continue
            raise EstimateError(f"point {int(p)}: window of {ks.size} samples holds {periods_f:.6f} periods, "
                                f"not a whole number")
        est = estimate_point(u, y, w, dt, periods)
        pt = {"point_index": int(p), "w_rad_s": w, "gain_db": est.gain_db, "phase_deg": est.phase_deg,
              "amplitude": float(amp[sel[0]]), "periods": periods, "quality_db": est.quality_db,
              "coherence": est.coherence, "thd": est.thd, "response": est.response}
        if signals:
            pt["signals"] = {name: _against(estimate_point(u, _column(x, ks), w, dt, periods))
                             for name, x in signals.items()}
        points.append(pt)
    points.sort(key=lambda d: d["w_rad_s"])
    ph = unwrap_deg(np.array([d["phase_deg"] for d in points]))
    for d, v in zip(points, ph):
        d["phase_deg"] = float(v)
    ext = locate([d["w_rad_s"] for d in points], [d["gain_db"] for d in points], min_prominence_db) \
        if len(points) >= 3 else {}
    # Only extrema the points resolve (neighbours within 1 %: a refined sweep) are reported.
    ext = {k: e for k, e in ext.items() if e.bracket_rad_s[1] / e.bracket_rad_s[0] - 1 <= 0.01}
    pk, dp = ext.get("peak"), ext.get("dip")
    if not points:
        raise EstimateError(f"no point could be recomputed: every measurement window has missing samples {skipped}")
    return {"injection": inj.name, "dt_s": dt, "timebase": "stamps" if stamps else "samples", "output": output,
            "points": points, "skipped_points": skipped,
            "w_r_rad_s": pk.w_rad_s if pk else math.nan, "w_ar_rad_s": dp.w_rad_s if dp else math.nan,
            "peak_db": pk.gain_db if pk else math.nan, "dip_db": dp.gain_db if dp else math.nan,
            "peak_to_dip_db": (pk.gain_db - dp.gain_db) if (pk and dp) else math.nan}


def _last_window(sel: np.ndarray, ek: np.ndarray, meas: np.ndarray) -> np.ndarray:
    """The measuring samples of one point (``sel``: its records) after its last settling one, in sample
    order: a point measured again after a fault (torsion.fr.sweep) settles again first, so its earlier,
    disturbed window is left out as the analyzer left it out."""
    sel = sel[np.argsort(ek[sel], kind="stable")]
    m = meas[sel]
    if not m.any():
        return sel[:0]
    sel, m = sel[:np.flatnonzero(m)[-1] + 1], m[:np.flatnonzero(m)[-1] + 1]   # (records after the sweep: point 0)
    settling = np.flatnonzero(~m)
    return sel[settling[-1] + 1:] if settling.size else sel


def _stamp_point(p: int, w: float, ks: np.ndarray, sel: np.ndarray, missing: list[int], y_of: dict[int, float],
                 cmd_of: dict[int, float], val: Any, amp: np.ndarray, t_exc: np.ndarray,
                 inj: Injection, signals: Mapping[str, Mapping[int, float]]) -> dict[str, Any]:
    """One stamp-timebase point from the samples present in the recording (see the module docstring)."""
    if len(missing) > MAX_MISSING_FRACTION * ks.size:
        return {"point_index": p, "w_rad_s": w, "samples_without_state_or_command": len(missing),
                "samples": int(ks.size)}
    keep = np.array([int(k) not in set(missing) for k in ks])
    ks, sel = ks[keep], sel[keep]
    t = (t_exc[sel] - t_exc[sel[0]]) * 1e-9
    u, y = _io_signals(inj, ks, val[sel], y_of, cmd_of)
    dt_med = float(np.median(np.diff(t))) if t.size > 1 else math.nan
    periods = max(1, int(round((t[-1] - t[0] + dt_med) * w / (2 * math.pi))))
    est = estimate_point_t(t, u, y, w, periods)
    pt: dict[str, Any] = {"point_index": p, "w_rad_s": w, "gain_db": est.gain_db, "phase_deg": est.phase_deg,
          "amplitude": float(amp[sel[0]]), "periods": periods, "quality_db": est.quality_db,
          "coherence": est.coherence, "thd": est.thd, "response": est.response,
          "dt_median_s": est.dt_median_s, "dt_max_s": est.dt_max_s,
          "samples_missing_from_recording": len(missing)}
    if est.dt_max_s > gap_limit_s(est.dt_median_s):   # a fault, as the analyzer sees it online (torsion.fr.sweep)
        pt["faults"] = [f"no sample for {est.dt_max_s:.3f} s (median period {est.dt_median_s:.4g} s)"]
    if signals:
        pt["signals"] = {name: _against(estimate_point_t(t, u, _column(x, ks), w, periods))
                         for name, x in signals.items()}
    return pt


def _column(x: Mapping[int, float], ks: np.ndarray) -> np.ndarray:
    return np.array([x[int(k)] for k in ks], float)


def _against(est: Any) -> dict[str, Any]:
    """A further signal's estimate against the response input (see the module docstring)."""
    return {"response": complex(est.response), "coherence": float(est.coherence), "quality_db": float(est.quality_db)}


def recompute_chirp(excitation: dict[str, np.ndarray], command: dict[str, np.ndarray], state: dict[str, np.ndarray],
                    *, output: str = "position[0]", injection: str = "plant_input") -> dict[str, Any]:
    """A chirp run recomputed from its raw signals (torsion bode's path): the measured sweeps'
    input and output (the injection point's recorded pair, as for a stepped sine), the same H1 on
    the same chirp (rebuilt from the Excitation frame_id). Returns what :func:`recompute` returns."""
    inj = injection_point(injection)
    if inj.loop_gain:
        raise EstimateError("chirp run: controller_output injection is not recomputed offline")
    ek = np.asarray(excitation["sample_index"], np.int64)
    frames = [str(f) for f in np.asarray(excitation["header.frame_id"]).tolist()]
    dts = np.asarray(state.get("dt_s", []), float)
    dts = dts[np.isfinite(dts) & (dts > 0)]
    if dts.size == 0:
        raise EstimateError("no State dt_s recorded: cannot tell the sample period")
    dt = float(np.median(dts))
    plan = ChirpPlan.from_frame_id(next(f for f in frames if f.startswith(CHIRP_MARK)), dt, inj.name)
    ch = plan.chirp()
    meas = np.asarray(excitation["measuring"], bool)
    ks = np.sort(ek[meas])
    need = plan.measure_periods * ch.period_samples
    if ks.size < need or np.any(np.diff(ks[:need]) != 1):
        raise EstimateError(f"chirp run: {ks.size} measured samples recorded (contiguous: "
                            f"{bool(ks.size and np.all(np.diff(ks) == 1))}), {need} needed: the recording is "
                            f"incomplete or lost samples")
    ks = ks[:need]
    y_of = dict(zip(np.asarray(state["sample_index"], np.int64).tolist(),
                    np.asarray(state[state_field(output)], float).tolist()))
    cmd_of = dict(zip(np.asarray(command["state_index"], np.int64).tolist(),
                      np.asarray(command["value"], float).tolist())) if inj.uses_command else {}
    missing = [int(k) for k in ks if k not in y_of or (inj.uses_command and k not in cmd_of)]
    if missing:
        raise EstimateError(f"chirp run: {len(missing)} measured samples without State or input in the bag")
    e_of = dict(zip(ek.tolist(), np.asarray(excitation["value"], float).tolist()))
    u, y = _io_signals(inj, ks, np.array([e_of[int(k)] for k in ks]), y_of, cmd_of)
    elapsed_s = (plan.settle_periods + plan.measure_periods) * ch.period_samples * dt
    res = chirp_result(h1_estimate(u, y, ch), ch, plan, elapsed_s)
    pts = [{**p.as_dict(), "response": p.estimate.response} for p in res.points]
    return {"injection": inj.name, "dt_s": dt, "timebase": "samples", "excitation": "chirp", "output": output,
            "points": pts, "skipped_points": [], "w_r_rad_s": res.w_r_rad_s, "w_ar_rad_s": res.w_ar_rad_s,
            "peak_db": res.peak.gain_db if res.peak else math.nan, "dip_db": res.dip.gain_db if res.dip else math.nan,
            "peak_to_dip_db": res.peak_to_dip_db}


_Signals = dict[str, np.ndarray]  # field name -> column, as torsion.bag.field_arrays gives


def read_bag_signals(bag: str | os.PathLike[str], *, output: str = "position[0]", prefix: str = "",
                     state_fields: Sequence[str] = (), command: bool = False) -> tuple[_Signals, _Signals, _Signals]:
    """Excitation, Command and State arrays of a bag (topics ``excitation``, ``command``, ``state``);
    ``state_fields``: further State fields to read (e.g. ``velocity[0]``); ``command``: read the
    Command topic whatever the injection (a reference injection's response does not need it)."""
    from torsion.bag import Bag, field_arrays
    b = Bag(bag)
    topics = b.topics()

    def find(name: str) -> str:
        for t in (f"{prefix}{name}", f"/{prefix}{name}", name, f"/{name}"):
            if t in topics:
                return t
        raise EstimateError(f"bag {bag} has no {name!r} topic; it has {sorted(topics)}")
    exc = field_arrays(b, find("excitation"), ["sample_index", "injection", "point_index", "w_rad_s", "amplitude",
                                               "value", "measuring", "header.stamp", "header.frame_id"])
    fields = ["sample_index", "dt_s", state_field(output), "header.stamp"]
    st = field_arrays(b, find("state"), fields + [f for f in map(state_field, state_fields) if f not in fields])
    inj = BY_CODE.get(int(exc["injection"][0]), PLANT_INPUT) if exc["injection"].size else PLANT_INPUT
    cmd = {}
    if inj.uses_command or command:
        cmd = field_arrays(b, find("command"), ["state_index", "value"])
    return exc, cmd, st


def recompute_bag(bag: str | os.PathLike[str], *, output: str = "position[0]", prefix: str = "",
                  min_prominence_db: float = 3.0) -> dict[str, Any]:
    exc, cmd, st = read_bag_signals(bag, output=output, prefix=prefix)
    return recompute(exc, cmd, st, output=output, min_prominence_db=min_prominence_db)


def write_recording_bag(rec: Recording, path: str | os.PathLike[str], *, dt_s: float, injection: str = "plant_input",
                        units: str = "oz-in", m: int = 2, frame_id: str = "", mode: int = 0) -> None:
    """Write a simulated sweep's raw signals (:class:`torsion.fr.simulate.Recording`)
    as a bag with the analyzer's and the plant's topics (excitation, command,
    state), serialized with the torsion_msgs definitions; no ROS needed.
    Only position[0] of the State is filled (the recorded output); ``mode``: the Commands' mode
    (torsion_msgs/Command: 0 torque, 1 voltage, 2 duty)."""
    from torsion.bag import BagWriter, MessageTypes
    mt = MessageTypes()
    store = mt.typestore
    names = {t: mt.ensure(f"torsion_msgs/msg/{t}") for t in ("Excitation", "Command", "State")}
    T = store.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    inj = injection_point(injection).code
    with BagWriter(path) as bag:
        for topic, t in (("excitation", "Excitation"), ("command", "Command"), ("state", "State")):
            bag.add_topic(topic, names[t])
        for i in range(rec.k.size):
            k = int(rec.k[i])
            t_ns = int(round(k * dt_s * 1e9))
            hdr = Header(stamp=Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000), frame_id="")
            ehdr = Header(stamp=hdr.stamp, frame_id=frame_id)  # type: ignore[attr-defined]  # a Header      # the analyzer's Excitation frame_id
            pos = np.zeros(m)
            pos[0] = rec.output[i]
            st = T[names["State"]](header=hdr, sample_index=k, dt_s=float(dt_s), units=units, position=pos,
                                   velocity=np.zeros(m), acceleration=np.zeros(m), torque=float(rec.command[i]),
                                   motor_current=math.nan, motor_voltage=math.nan, current_measured=False,
                                   rejected_commands=0, saturated_commands=0)
            ex = T[names["Excitation"]](header=ehdr, sample_index=k, injection=inj,
                                        point_index=max(0, int(rec.point_index[i])),
                                        w_rad_s=float(rec.w_rad_s[i]) if math.isfinite(rec.w_rad_s[i]) else 0.0,
                                        amplitude=0.0, value=float(rec.excitation[i]),
                                        measuring=bool(rec.measuring[i]))
            cm = T[names["Command"]](header=hdr, state_index=k, mode=mode, value=float(rec.command[i]))
            bag.write("state", t_ns, store.serialize_cdr(st, names["State"]))
            bag.write("excitation", t_ns, store.serialize_cdr(ex, names["Excitation"]))
            bag.write("command", t_ns, store.serialize_cdr(cm, names["Command"]))


__all__ = ["recompute", "recompute_chirp", "recompute_bag", "read_bag_signals", "write_recording_bag",
           "INJECTION_NAMES", "state_field"]


def _io_signals(inj: Injection, ks: np.ndarray, e: np.ndarray, y_of: dict[int, float],
                cmd_of: dict[int, float]) -> tuple[np.ndarray, np.ndarray]:
    """Input and output of one window: the injection point's pair of the recorded excitation,
    output and command (:meth:`torsion.sim.Injection.recorded_pair`)."""
    y = np.array([y_of[int(k)] for k in ks])
    u = np.array([cmd_of[int(k)] for k in ks]) if inj.uses_command else None
    return inj.recorded_pair(e, y, u)
