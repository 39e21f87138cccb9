"""The periodic log chirp (torsion.fr.chirp): exact in periodic steady state, a fifth of the stepped
sine's samples on lofaro2008's open loop, and its coherence says where noise takes over (at w_ar)."""
import math

import numpy as np
import pytest

from torsion.fit.response import sampled_response
from torsion.fr import SweepPlan, gains_for
from torsion.fr.broadband import h1_estimate, simulate_multisine
from torsion.fr.chirp import log_chirp, period_for
from torsion.fr.errors import PlanError
from torsion.fr.simulate import simulate_sweep
from torsion.model import ChainModel
from torsion.params import load

DT = 1e-3


def test_chirp_is_a_periodic_log_sweep():
    ch = log_chirp(DT, 20.0, 1000.0, 3.2, 0.05)
    x, n = ch.signal, ch.period_samples
    assert n == 3200 and np.max(np.abs(x)) <= 0.05
    # instantaneous frequency from zero crossings: log-spaced from ~20 to ~1000 rad/s
    zc = np.flatnonzero(np.diff(np.signbit(x)))
    f = math.pi / (np.diff(zc) * DT)
    assert 18 < f[0] < 30 and 850 < f[-1] < 1100      # (half-period estimates, to within a sample)
    # periodic: the value continues smoothly across the wrap (a whole number of turns)
    assert abs(x[0]) < 1e-12 and abs(x[-1] - 0.05 * math.sin(-1000.0 * DT)) < 0.05 * 0.05
    w = ch.w_rad_s
    assert w[0] >= 20.0 and w[-1] <= 1000.0 and np.allclose(np.diff(w), 2 * math.pi / 3.2)
    with pytest.raises(PlanError, match="too short"):
        log_chirp(DT, 1.0, 1000.0, 3.2, 0.05)
    with pytest.raises(PlanError, match="Nyquist"):
        log_chirp(DT, 20.0, 4000.0, 3.2, 0.05)


@pytest.fixture(scope="module")
def lofaro_runs():
    p = load("lofaro2008")
    m = ChainModel(p)
    loop = gains_for(p, 20.0)
    plan = SweepPlan(dt_s=DT, w_min_rad_s=20.0, w_max_rad_s=1000.0, points_per_decade=20, amplitude=0.05)
    stepped, rec = simulate_sweep(m, plan, loop=loop, record=True)
    ch = log_chirp(DT, 20.0, 1000.0, period_for(20.0, 2 * 0.0092 * m.w_r_rad_s, 2.0), 0.05)
    u, y = simulate_multisine(m, ch, loop=loop, settle_periods=1, measure_periods=2)
    return m, stepped, rec.k.size, ch, u, y


def test_chirp_bins_are_the_exact_zoh_response(lofaro_runs):
    m, _, _, ch, u, y = lofaro_runs
    h = h1_estimate(u, y, ch)
    G = sampled_response(m, h["w_rad_s"], DT)
    assert np.max(np.abs(h["response"] / G - 1)) < 1e-6
    assert h["coherence"].min() > 0.99999


def test_chirp_with_noise_against_the_stepped_sine(lofaro_runs):
    """Position noise of 2e-6 rad rms (seeded): where the chirp's coherence >= 0.99 and away from
    w_ar it is within 0.5 dB of the stepped sine (compared through their errors against the exact
    ZOH model, interpolated to the stepped frequencies), with under a fifth of its samples; its
    coherence falls where the output is smallest."""
    m, stepped, stepped_samples, ch, u, y = lofaro_runs
    rng = np.random.default_rng(3)
    h = h1_estimate(u, y + rng.normal(0, 2e-6, y.size), ch)
    w, coh = h["w_rad_s"], h["coherence"]
    err = h["gain_db"] - 20 * np.log10(np.abs(sampled_response(m, w, DT)))
    a = stepped.arrays()
    es = a["gain_db"] - 20 * np.log10(np.abs(sampled_response(m, a["w_rad_s"], DT)))
    ec, cc = np.interp(a["w_rad_s"], w, err), np.interp(a["w_rad_s"], w, coh)
    away = np.abs(np.log(a["w_rad_s"] / m.w_ar_rad_s)) > math.log(1.05)
    sel = away & (cc >= 0.99)
    print(f"chirp {(1 + 2) * ch.period_samples} samples vs stepped {stepped_samples}; {sel.sum()} of {away.sum()} "
          f"stepped points away from w_ar compared, max |chirp - stepped| {np.max(np.abs(ec[sel] - es[sel])):.3f} dB; "
          f"not compared: {np.round(a['w_rad_s'][away & ~sel], 1).tolist()} rad/s")
    assert (1 + 2) * ch.period_samples < stepped_samples / 5
    assert sel.sum() >= 0.8 * away.sum()
    assert np.max(np.abs(ec[sel] - es[sel])) < 0.5
    # the coherence says where the noise takes over: where the output is smallest (the top of the band,
    # |G| ~ 1/(J_a w^2)), never at the low end where the output is large
    assert coh[w > 900].min() < 0.99 and coh[w < 0.5 * m.w_ar_rad_s].min() > 0.999


def run_chirp_machine(model, plan, loop):
    """The analyzer's per-sample protocol on a ChirpMachine, against PlantSim; the raw signals as a
    Recording (what a bag of the run holds)."""
    from torsion.fr.chirp import ChirpMachine
    from torsion.fr.simulate import Recording
    from torsion.sim import PlantSim
    mach, sim = ChirpMachine(plan), PlantSim(model, plan.dt_s)
    rows = []
    k = 0
    while not mach.finished:
        meas = sim.measurement()
        r = mach.excitation(k)
        cur, measuring = mach.current, mach.measuring
        u = loop.command(r, meas.position[0], meas.velocity[0])
        mach.feed(k, u, meas.position[0], command=u)
        rows.append((k, r, u, meas.position[0], cur.index, measuring, cur.w_rad_s))
        sim.step(u)
        k += 1
    cols = list(zip(*rows))
    rec = Recording(*(np.asarray(c) for c in cols))
    return mach, rec


def test_chirp_machine_through_a_bag_torsion_bode_and_torsion_fit(tmp_path, capsys):
    """The chirp as the analyzer runs it (ChirpMachine, sample by sample), its raw signals written as a
    bag with the analyzer's Excitation frame_id: torsion bode recomputes the same bins, torsion fit
    gives back lofaro2008 from them."""
    import json

    from torsion.cli import main
    from torsion.fr.chirp import ChirpPlan
    from torsion.fr.offline import recompute_bag, write_recording_bag
    p = load("lofaro2008")
    m = ChainModel(p)
    plan = ChirpPlan(dt_s=DT, w_min_rad_s=20.0, w_max_rad_s=1000.0, amplitude=0.05, resolution_rad_s=2.0)
    mach, rec = run_chirp_machine(m, plan, gains_for(p, 20.0))
    res = mach.result
    assert res.status == "complete" and len(res.points) == plan.chirp().bins.size
    assert abs(res.w_r_rad_s / m.w_r_rad_s - 1) < 2e-3 and abs(res.w_ar_rad_s / m.w_ar_rad_s - 1) < 2e-3
    write_recording_bag(rec, tmp_path / "chirp", dt_s=DT, frame_id=plan.frame_id())
    off = recompute_bag(tmp_path / "chirp")
    assert off["excitation"] == "chirp"
    np.testing.assert_allclose([q["gain_db"] for q in off["points"]], res.arrays()["gain_db"], atol=1e-9)
    assert main(["bode", str(tmp_path / "chirp"), "--model", "lofaro2008", "--out", str(tmp_path / "bode")]) == 0
    doc = json.loads((tmp_path / "bode" / "bode.json").read_text())
    assert max(abs(q["gain_error_db"]) for q in doc["points"]) < 1e-4
    capsys.readouterr()
    assert main(["fit", str(tmp_path / "bode" / "bode.json"), "--structure", "two-inertia",
                 "--fix", "B_a=0", "--fix", "B_L=0", "--json"]) == 0
    fitted = json.loads(capsys.readouterr().out)["params"]
    assert fitted["inertias"] == pytest.approx([0.0023, 0.0033], rel=1e-4)
    assert fitted["couplers"][0]["stiffness"] == pytest.approx(55.0, rel=1e-4)


def test_chirp_machine_guards_and_plans():
    from torsion.fr.chirp import ChirpMachine, ChirpPlan
    with pytest.raises(PlanError, match="evenly spaced samples"):
        ChirpPlan(dt_s=DT, timebase="stamps")
    with pytest.raises(PlanError, match="two measured sweeps"):
        ChirpPlan(dt_s=DT, measure_periods=1)
    mach = ChirpMachine(ChirpPlan(dt_s=DT, command_limit=0.01))
    mach.excitation(0)
    mach.feed(0, 0.02, 0.0, command=0.02)
    assert mach.aborted and "command |u| = 0.02 exceeds command_limit 0.01" in mach.result.reason
    assert mach.excitation(1) == 0.0


def test_a_fault_note_marks_every_bin_of_the_chirp():
    """Issue 21 item 6, the chirp's share: every bin is estimated from the whole record, so a plant fault
    noted while the chirp runs (ChirpMachine.note, as SweepMachine.note) marks every bin, once per reason;
    the estimate itself is the record's (y = u / 2: -6.02 dB on every bin)."""
    from torsion.fr.chirp import ChirpMachine, ChirpPlan
    mach = ChirpMachine(ChirpPlan(dt_s=DT, w_min_rad_s=20.0, w_max_rad_s=200.0, resolution_rad_s=5.0))
    k = 0
    while not mach.finished:
        r = mach.excitation(k)
        if k == 100:
            mach.note("rig/drive: drive: 5 status replies in a row timed out")
            mach.note("rig/drive: drive: 5 status replies in a row timed out")
        mach.feed(k, r, 0.5 * r)
        k += 1
    res = mach.result
    assert res.status == "complete" and res.points
    assert all(p.faults == ("rig/drive: drive: 5 status replies in a row timed out",) for p in res.points)
    assert res.as_dict()["affected_points"] == [p.spec.index for p in res.points]
    assert all(abs(p.gain_db - 20 * math.log10(0.5)) < 1e-6 for p in res.points)
