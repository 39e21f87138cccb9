"""The periodic log chirp (torsion.fr.chirp): exact in periodic steady state, a fifth of the stepped
sine's samples on lofaro2008's open loop, and its coherence says where noise takes over (at w_ar)."""
import math

import numpy as np
import pytest

from torsion.fr import SweepPlan, gains_for
from torsion.fr.broadband import h1_estimate, simulate_multisine
from torsion.fr.chirp import log_chirp, period_for
from torsion.fr.errors import PlanError
from torsion.fr.simulate import simulate_sweep
from torsion.fit.response import sampled_response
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
