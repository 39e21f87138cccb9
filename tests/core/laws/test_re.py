"""Resonance equalization: the identified Fig. 29 structure reproduces Eq. 37, and Table 3 on the analytic loop."""
import control
import numpy as np
import pytest

from torsion import params as params_mod
from torsion.laws import build_law
from torsion.laws.closed_loop import continuous_loop_matrix, continuous_response, resonance_metrics, sampled_loop
from torsion.model import ChainModel

BASE = params_mod.load("lofaro2008")
#: Table 3: ratio -> (TR mag change dB, TR phase change deg, closed-loop dB separation, open-loop dB separation)
TABLE3 = {100: (12.53, 82.1, 0.0, 40.1), 10: (2.5, 18.2, 0.4, 20.8), 2: (0.4, 4.6, 0.5, 9.5),
          1.435: (0.2, 3.5, 0.3, 7.7), 0.5: (0.1, 1.6, 0.5, 3.5), 0.1: (0.0, 0.3, 0.0, 0.8),
          0.01: (0.0, 0.1, 0.0, 0.1)}


def test_structure_reproduces_eq37():
    mdl = ChainModel(BASE, "voltage")
    A, B = continuous_loop_matrix(mdl, build_law({"law": "re"}))
    tf = control.ss2tf(A, B, mdl.C[:1], np.zeros((1, 1)))
    num, den = np.trim_zeros(tf.num[0][0], "f"), tf.den[0][0]
    num, den = num / den[0], den / den[0]
    num = num[np.abs(num) > 1e-6 * np.max(np.abs(num))]
    # thesis Eq. 37 (its 1.041E16 and trailing "s^2" are typos: 6.244e8 * K_c/J_L = 1.041e13)
    np.testing.assert_allclose(num, [6.244e8, 9.461e8, 1.041e13], rtol=1e-3)
    np.testing.assert_allclose(den[:5], [1.0, 217.5, 6.261e7, 1.035e8, 1.043e12], rtol=1e-3)
    assert abs(den[5]) < 1e-6 * den[4]      # the rate loop's free integrator


def _metrics(ratio):
    p = BASE.replace(inertias=(0.0023, 0.0023 * ratio))
    mt, mv = ChainModel(p), ChainModel(p, "voltage")
    law = build_law({"law": "re"})
    re = resonance_metrics(lambda w: continuous_response(mv, law, w), mt.w_ar_rad_s, mt.w_r_rad_s)
    ol = resonance_metrics(lambda w: mt.frequency_response(w, 0), mt.w_ar_rad_s, mt.w_r_rad_s)
    return re, ol


def test_table3_on_the_analytic_loop(capsys):
    rows = {r: _metrics(r) for r in TABLE3}
    with capsys.disabled():
        print("\n  ratio  TR mag dB (thesis)  TR phase deg (thesis)  CL sep dB (thesis)  OL sep dB (thesis)")
        for r, (re, ol) in rows.items():
            t = TABLE3[r]
            print(f"  {r:6g} {re['tr_mag_change_db']:7.2f} ({t[0]:5.2f})   {re['tr_phase_change_deg']:7.2f} ({t[1]:5.1f})"
                  f"        {re['db_separation_db']:6.2f} ({t[2]:3.1f})       {ol['db_separation_db']:6.2f} ({t[3]:4.1f})")
    re, ol = rows[1.435]
    assert re["tr_mag_change_db"] < 1.0            # flat around TR: 0.53 dB (thesis 0.2; Fig. 30 text ~1 dB)
    assert ol["tr_mag_change_db"] > 60.0           # from the open loop's 69 dB (detrended; raw peak-to-dip 64.17)
    assert ol["db_separation_db"] == pytest.approx(7.73, abs=0.15)
    for r in (100, 10, 2, 1.435, 0.5):             # phase change around TR as the thesis reports it
        assert rows[r][0]["tr_phase_change_deg"] == pytest.approx(TABLE3[r][1], rel=0.1)
        assert rows[r][0]["tr_mag_change_db"] == pytest.approx(TABLE3[r][0], abs=0.5)


def test_sampled_re_needs_microsecond_periods():
    """The thesis gains make a 7.9 krad/s, zeta 0.014 electromechanical mode: sampled, the loop is
    unstable at 10 us and only marginal (the integrator) at 2 us."""
    mdl, law = ChainModel(BASE, "voltage"), build_law({"law": "re"})
    A, _ = continuous_loop_matrix(mdl, law)
    fast = max(np.linalg.eigvals(A), key=lambda z: abs(z))
    assert abs(fast.imag) == pytest.approx(7911, rel=0.01)
    assert sampled_loop(mdl, law, 1e-5).stability == "unstable"
    assert sampled_loop(mdl, law, 2e-6).stability == "marginal"
