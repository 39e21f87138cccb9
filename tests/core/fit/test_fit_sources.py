"""Issue 18 item 4 on synthetic rig-like data (exact sampled model + seeded noise): sources with their
own sample periods, points at or above a source's Nyquist, points below the coherence floor, the
weights of the measured coherence, and what the covariance says the data cannot separate."""
import json

import numpy as np
import pytest
from synth import SETS, noisy, synthetic

from torsion.cli import main
from torsion.fit import Space, fit, from_points
from torsion.fit.data import COHERENCE_FLOOR, merge
from torsion.fit.response import sampled_response
from torsion.model import ChainModel
from torsion.params import load, to_mapping

ELECTRICS = ("resistance", "inductance", "back_emf", "torque_constant", "supply_voltage")
#: the emulated "unknown" rig of the walkthrough (torsion_rig_driver/config/unknown_rig.yaml) with a delay
RIG = {**to_mapping(load("lofaro2008")), "inertias": [0.0023, 0.0041], "couplers": [{"stiffness": 62.0, "damping": 0.008}],
       "damping": [0.004, 0.012]}
RIG["motor"] = {**RIG["motor"], "drive_pole_rad_s": 70.0}


def _band(truth, lo, hi, dt, seed, n=16):
    """One rig band: n log-spaced points at the band's own period dt, 0.1 dB / 1 deg of noise."""
    w = np.logspace(np.log10(lo), np.log10(hi), n)
    G = sampled_response(ChainModel(truth, "duty"), w, dt)
    g, ph = noisy(G, np.random.default_rng(seed))
    return w, g, ph


def _rig_sources(delay_s=4.0e-3):
    from torsion.params import from_mapping
    truth = from_mapping({**RIG, "delay_s": delay_s})
    parts = []
    for (lo, hi, dt), seed in zip(((20.0, 110.0, 0.00821149), (110.0, 350.0, 0.00799321)), (1, 2)):
        w, g, ph = _band(truth, lo, hi, dt, seed)
        parts.append(from_points(w, g, ph, coherence=np.full(w.size, 0.999), periods=np.full(w.size, 20),
                                 dt_s=dt, input="duty", units="oz-in", source=f"band {lo:g}-{hi:g}"))
    return truth, parts


def test_sources_with_their_own_sample_periods_are_fitted_each_through_its_zoh():
    """The issue's two periods (8.21 and 7.99 ms, 2.7 % apart; refused before): merged, each band keeps
    its own ZOH, and the fit finds the rig (pole, delay, inertias, stiffness) as from one source."""
    truth, parts = _rig_sources()
    data = merge(parts)
    assert data.group_dt_s == (0.00821149, 0.00799321) and set(np.unique(data.group)) == {0, 1}
    fixed = {f"motor.{k}": getattr(truth.motor, k) for k in ELECTRICS}
    res = fit(data, Space(2, "duty", drive_pole=True, delay=True), units="oz-in", fixed=fixed)
    for k, t in (("inertias[0]", 0.0023), ("inertias[1]", 0.0041), ("couplers[0].stiffness", 62.0),
                 ("motor.drive_pole_rad_s", 70.0), ("delay_s", 4.0e-3)):
        print(f"{k}: {res.values[k]:.6g} truth {t:.6g} ({100 * (res.values[k] / t - 1):+.2f} %), std {res.std[k]:.3g}")
        assert abs(res.values[k] / t - 1) < 0.02, k
    assert res.residual_gain_db_rms < 0.15 and res.residual_phase_deg_rms < 1.5
    # one ZOH at the mean period does not explain the data as well: the periods matter at the top
    one = from_points(data.w_rad_s, data.gain_db, data.phase_deg, coherence=data.coherence,
                      periods=np.full(data.w_rad_s.size, 20), dt_s=data.dt_s, input="duty", units="oz-in")
    res1 = fit(one, Space(2, "duty", drive_pole=True, delay=True), units="oz-in", fixed=fixed)
    assert res1.residual_phase_deg_rms > res.residual_phase_deg_rms


def test_points_at_or_above_nyquist_are_left_out_with_a_warning(tmp_path, capsys):
    """One point above a source's Nyquist refused the whole bag before; now it is left out and said."""
    truth, parts = _rig_sources()
    w, g, ph = _band(truth, 110.0, 350.0, 0.009, 3)
    assert w[-1] > np.pi / 0.009
    pts = [{"w_rad_s": float(a), "gain_db": float(b), "phase_deg": float(c), "coherence": 0.999, "periods": 20}
           for a, b, c in zip(w, g, ph)]
    path = tmp_path / "bode.json"
    path.write_text(json.dumps({"injection": "plant_input", "dt_s": 0.009, "units": "oz-in", "input": "duty",
                                "points": pts}))
    low = tmp_path / "low.json"
    wl, gl, phl = _band(truth, 20.0, 110.0, 0.009, 4)
    low.write_text(json.dumps({"injection": "plant_input", "dt_s": 0.009, "units": "oz-in", "input": "duty",
                               "points": [{"w_rad_s": float(a), "gain_db": float(b), "phase_deg": float(c),
                                           "coherence": 0.999, "periods": 20} for a, b, c in zip(wl, gl, phl)]}))
    assert main(["fit", str(low), str(path), "--structure", "two-inertia", "--motor", "lofaro2008", "--drive-pole",
                 "--delay", "--out", str(tmp_path / "fit"), "--json"]) == 0
    out = capsys.readouterr()
    above = [float(x) for x in w if x >= np.pi / 0.009]
    assert len(above) >= 1
    for x in above:
        assert f"point at {x:.4g} rad/s left out: at or above Nyquist" in out.err
    doc = json.loads(out.out)
    assert [p["w_rad_s"] for p in doc["left_out"]] == pytest.approx(above)
    assert doc["points"] == 32 - len(above)


def test_points_below_the_coherence_floor_are_left_out_and_listed():
    """High-band points whose periods disagree (a host stall, a wrecked window: coherence 0.05-0.3 as the
    issue's rig at load 3.4 measured) are left out, listed, and the fit is that of the good points."""
    truth, parts = _rig_sources()
    hi = parts[1]
    rng = np.random.default_rng(7)
    bad = np.arange(hi.w_rad_s.size) % 3 == 0
    coh = np.where(bad, rng.uniform(0.05, 0.3, hi.w_rad_s.size), 0.999)
    gain = np.where(bad, hi.gain_db + rng.normal(0, 6, hi.w_rad_s.size), hi.gain_db)
    phase = np.where(bad, hi.phase_deg + rng.normal(0, 60, hi.w_rad_s.size), hi.phase_deg)
    wrecked = from_points(hi.w_rad_s, gain, phase, coherence=coh, periods=np.full(coh.size, 40), dt_s=hi.dt_s,
                          input="duty", units="oz-in", source="high")
    assert [x["w_rad_s"] for x in wrecked.left_out] == pytest.approx(list(hi.w_rad_s[bad]))
    assert all(f"below the floor {COHERENCE_FLOOR:g}" in x["reason"] for x in wrecked.left_out)
    data = merge([parts[0], wrecked])
    fixed = {f"motor.{k}": getattr(truth.motor, k) for k in ELECTRICS}
    res = fit(data, Space(2, "duty", drive_pole=True, delay=True), units="oz-in", fixed=fixed)
    for k, t in (("inertias[0]", 0.0023), ("inertias[1]", 0.0041), ("couplers[0].stiffness", 62.0),
                 ("motor.drive_pole_rad_s", 70.0)):
        assert abs(res.values[k] / t - 1) < 0.03, k


def test_coherence_weights_count_the_periods_averaged():
    """A point's variance is one period's, (1 - c) / c, over the P - 1 degrees of freedom of its P periods."""
    d = from_points([10.0, 20.0, 30.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], coherence=[0.99, 0.99, 0.99],
                    periods=[6, 41, None])
    var = d.sigma ** 2 - 1e-6
    assert var[0] == pytest.approx(0.01 / 0.99 / 5) and var[1] == pytest.approx(0.01 / 0.99 / 40)
    assert var[2] == pytest.approx(0.01 / 0.99)


def test_the_covariance_names_what_the_data_cannot_separate():
    """The servo set swept from 40 rad/s only (well above its rigid-body corner (B_a + B_L) / J_t = 5
    rad/s): the actuator's damping to ground and the coupler damping trade off (each on its own
    within 20 %, but not separated); on the full band from 2 rad/s nothing is flagged."""
    mapping, band, dt = SETS["servo-si"]
    truth, data = synthetic(mapping, (40.0, band[1]), dt, seed=0)
    res = fit(data, Space(2), units=truth.units)
    assert [set(x["parameters"]) for x in res.not_separated] == [{"damping[0]", "couplers[0].damping"}]
    assert res.not_separated[0]["max_correlation"] > 0.9
    truth, data = synthetic(mapping, band, dt, seed=0)
    assert fit(data, Space(2), units=truth.units).not_separated == ()


def test_too_few_points_after_leaving_out_says_why():
    """A rig at load ~14 (the walkthrough's high band: 4 points, every one below the floor) with a low
    band cut short: the refusal counts what was left out, not only what is left."""
    truth, parts = _rig_sources()
    lo = parts[0]
    short = from_points(lo.w_rad_s[:3], lo.gain_db[:3], lo.phase_deg[:3], coherence=[0.999] * 3, periods=[6] * 3,
                        dt_s=lo.dt_s, input="duty", units="oz-in", source="low")
    hi = parts[1]
    wrecked = from_points(hi.w_rad_s[:4], hi.gain_db[:4], hi.phase_deg[:4], coherence=[0.02, 0.04, 0.1, 0.1],
                          dt_s=hi.dt_s, input="duty", units="oz-in", source="high")
    fixed = {f"motor.{k}": getattr(truth.motor, k) for k in ELECTRICS}
    with pytest.raises(Exception, match=r"too few points: 3 point\(s\) \(4 left out: at or above Nyquist or below "
                                        r"the coherence floor"):
        fit(merge([short, wrecked]), Space(2, "duty", drive_pole=True, delay=True), units="oz-in", fixed=fixed)
