"""Notch and low-pass: where the discrete filters put their features, and what they do to the loop."""
import math

import numpy as np
import pytest

from torsion import params as params_mod
from torsion.errors import LawError
from torsion.laws import _filters, build_law
from torsion.laws.closed_loop import resonant_peak, sampled_loop
from torsion.model import ChainModel

P = params_mod.load("lofaro2008")
MDL = ChainModel(P)


def _gain(f, w, dt):
    a, b, c, d = f
    z = np.exp(1j * w * dt)
    return complex((c @ np.linalg.solve(z * np.eye(a.shape[0]) - a, b) + d)[0, 0])


@pytest.mark.parametrize("dt", [1e-4, 1e-3, 7e-3])
def test_notch_prewarped_centre_and_width(dt):
    w0 = MDL.w_r_rad_s
    f = _filters.notch(w0, 0.04, 0.0, dt)
    assert abs(_gain(f, w0, dt)) < 1e-9                   # zero exactly at w_r in discrete time
    assert abs(_gain(f, 1e-3, dt)) == pytest.approx(1.0, rel=1e-9)
    # -3 dB band edges of the continuous prototype, w0 (sqrt(1 + 0.04^2) -+ 0.04); the bilinear
    # map keeps them to 0.05 dB while w0 dt is small, and narrows the band near Nyquist (7 ms:
    # w0 dt = 1.41 rad, the edges sit at -1.7 dB)
    for edge in (w0 * (math.sqrt(1 + 0.04 ** 2) - 0.04), w0 * (math.sqrt(1 + 0.04 ** 2) + 0.04)):
        g = 20 * math.log10(abs(_gain(f, edge, dt)))
        if dt <= 1e-3:
            assert g == pytest.approx(-3.0103, abs=0.05)
        else:
            assert -3.0103 < g < -1.0


def test_notch_depth():
    f = _filters.notch(200.0, 0.04, 0.004, 1e-4)
    assert 20 * math.log10(abs(_gain(f, 200.0, 1e-4))) == pytest.approx(-20.0, abs=0.01)


@pytest.mark.parametrize("dt", [1e-4, 1e-3, 7e-3])
def test_butterworth_corner_and_rolloff(dt):
    wc = 0.5 * (MDL.w_ar_rad_s + MDL.w_r_rad_s)
    f = _filters.butterworth_lowpass(wc, 4, dt)
    assert 20 * math.log10(abs(_gain(f, wc, dt))) == pytest.approx(-3.0103, abs=1e-6)
    assert abs(_gain(f, 1e-3, dt)) == pytest.approx(1.0, rel=1e-6)
    if dt <= 1e-4:  # -80 dB/dec, as a continuous 4th-order filter (far from Nyquist)
        w2 = 5 * wc
        assert 20 * math.log10(abs(_gain(f, w2, dt))) == pytest.approx(-80 * math.log10(5), abs=1.0)


def test_filter_above_nyquist_rejected():
    with pytest.raises(LawError, match="Nyquist"):
        build_law({"law": "notch", "notch_w_rad_s": 5000.0}).lti(1e-3)


def _loop(cfg, dt=1e-3):
    return sampled_loop(MDL, build_law({"kp": 0.3, **cfg}), dt)


def test_notch_and_lowpass_reduce_the_resonant_peak_and_raise_gain_margin(capsys):
    """Thesis App. D/E (P gain 0.3, torque, 1 ms): closed-loop th_a/r peak near w_r and margins."""
    band = (0.5 * MDL.w_ar_rad_s, 1.5 * MDL.w_r_rad_s)
    res = {}
    for name in ("p", "notch", "lowpass"):
        loop = _loop({"law": name})
        res[name] = {**resonant_peak(loop, band), **loop.margins()}
    with capsys.disabled():
        for name, r in res.items():
            print(f"\n  {name:8s} peak {r['resonant_peak_db']:7.2f} dB at {r['resonant_peak_w_rad_s']:6.1f} rad/s, "
                  f"GM {r['gain_margin_db']:6.2f} dB, PM {r['phase_margin_deg']:6.2f} deg at "
                  f"{r['phase_margin_w_rad_s']:.2f} rad/s")
    d_notch = res["p"]["resonant_peak_db"] - res["notch"]["resonant_peak_db"]
    d_lp = res["p"]["resonant_peak_db"] - res["lowpass"]["resonant_peak_db"]
    assert d_notch > 12.0     # measured 14.6 dB
    assert d_lp > 6.0         # measured 8.1 dB
    assert res["notch"]["gain_margin_db"] > res["p"]["gain_margin_db"] + 10.0
    assert res["lowpass"]["gain_margin_db"] > res["p"]["gain_margin_db"] + 10.0


def test_phase_margin_with_pd():
    """Phase margin is set at the rigid-body crossover (~7.8 rad/s with kd = 0.02, 1 ms), far below w_r:
    the notch leaves it (within 0.5 deg) and the low-pass costs phase there (> 5 deg). Neither gains
    phase margin on this collocated loop: a measured fact, reported as such."""
    p_ = _loop({"law": "p", "kd": 0.02}).margins()
    n_ = _loop({"law": "notch", "kd": 0.02}).margins()
    lp = _loop({"law": "lowpass", "kd": 0.02}).margins()
    assert p_["phase_margin_w_rad_s"] < 10 and p_["phase_margin_deg"] > 20
    assert n_["phase_margin_deg"] == pytest.approx(p_["phase_margin_deg"], abs=0.5)
    assert lp["phase_margin_deg"] < p_["phase_margin_deg"] - 5


@pytest.mark.parametrize("order", [2, 3, 4, 6])
@pytest.mark.parametrize("dt", [1e-3, 1e-5, 2e-6])
def test_lowpass_realization_is_well_conditioned(order, dt):
    """The law's low-pass poles are where Tustin puts the prewarped analog Butterworth poles, to 1e-6
    relative in s, even at small wc dt (a companion-form realization of the whole polynomial misplaced
    them by ~10 rad/s at wc dt = 1.2e-3 and made a stable loop read as unstable); unity DC gain."""
    import math

    import scipy.signal

    from torsion.laws import _filters
    wc = 120.0
    a, b, c, d = _filters.butterworth_lowpass(wc, order, dt)
    wp = 2 / dt * math.tan(wc * dt / 2)
    sa = np.roots(scipy.signal.butter(order, wp, analog=True)[1])
    want = np.log((1 + sa * dt / 2) / (1 - sa * dt / 2)) / dt
    got = np.log(np.linalg.eigvals(a).astype(complex)) / dt
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(want), rtol=1e-6)
    dc = (c @ np.linalg.solve(np.eye(a.shape[0]) - a, b) + d)[0, 0]
    assert dc == pytest.approx(1.0, abs=1e-7)   # I - A has entries ~(wc dt)^2: the evaluation's own rounding


def test_pd_lowpass_loop_stable_at_every_period():
    """The shipped PD + low-pass design (kd 0.05, corner 120 rad/s) is stable from 2 us to 7 ms
    (it read as unstable at 1e-5 s before the low-pass was realized in second-order sections)."""
    for dt in (2e-6, 1e-5, 1e-4, 1e-3, 7e-3):
        assert _loop({"law": "lowpass", "kd": 0.05, "cutoff_w_rad_s": 120.0}, dt).stability == "stable", dt
