"""Floors of issue 11 on synthetic responses (exact ZOH model + seeded noise, 0.1 dB / 1 deg).

Two inertias: three parameter sets unlike lofaro2008 (tests/core/fit/synth.py), 60 points each
(40 log-spaced over the band, 10 within +-7 % of w_ar and of w_r, as the analyzer's refinement
measures them): every fitted parameter within 2 % (inertias, stiffness) and 20 % (dampings) of
the truth, and within 3 standard errors. A three-inertia chain: modal frequencies within 1 %.
The drive through its electrics (duty) with a hidden drive pole and delay: pole within 5 %.
"""
import numpy as np
import pytest
from synth import SETS, synthetic

from torsion.fit import FitError, Space, fit
from torsion.fit.space import values_of
from torsion.model import ChainModel
from torsion.params import load, to_mapping

ELECTRICS = ("resistance", "inductance", "back_emf", "torque_constant", "supply_voltage")


@pytest.mark.parametrize("name", sorted(SETS))
def test_two_inertia_parameters_within_floor_and_three_std(name):
    mapping, band, dt = SETS[name]
    truth, data = synthetic(mapping, band, dt, seed=0)
    assert data.w_rad_s.size == 60
    res = fit(data, Space(2), units=truth.units)
    assert res.converged
    tv = values_of(truth, Space(2))
    for k in res.free:
        rel = res.values[k] / tv[k] - 1
        z = (res.values[k] - tv[k]) / res.std[k]
        print(f"{name} {k}: fitted {res.values[k]:.6g} truth {tv[k]:.6g} ({100 * rel:+.2f} %), std {res.std[k]:.3g} "
              f"(z {z:+.2f})")
        assert abs(rel) < (0.20 if Space(2).is_damping(k) else 0.02), k
        assert abs(z) < 3.0, k
    # the residual is the noise put in (0.1 dB, 1 deg), nothing more
    assert 0.06 < res.residual_gain_db_rms < 0.14 and 0.6 < res.residual_phase_deg_rms < 1.4
    mt = ChainModel(truth)
    assert abs(res.antiresonances_rad_s[0] / mt.w_ar_rad_s - 1) < 2e-3
    assert abs(res.modal_frequencies_rad_s[1] / mt.w_r_rad_s - 1) < 2e-3


def test_damping_too_small_to_show_is_flagged_with_an_honest_std():
    """The servo set with 1/100 of its actuator's damping to ground (1e-5 N m s/rad: a rigid-body
    corner at 4 rad/s from the load's damping alone): the data cannot tell it from zero; the fit
    says so (poorly determined) and its standard error still covers the truth."""
    mapping, band, dt = SETS["servo-si"]
    truth, data = synthetic({**mapping, "damping": [1.0e-5, 4.0e-3]}, band, dt, seed=0)
    res = fit(data, Space(2), units=truth.units)
    tv = values_of(truth, Space(2))
    assert res.poorly_determined == ("damping[0]",)
    for k in res.free:
        assert abs(res.values[k] - tv[k]) < 3 * res.std[k], k


def test_three_inertia_chain_modal_frequencies_within_one_percent():
    chain = {"units": "SI", "inertias": [1.0e-3, 2.5e-3, 1.5e-3],
             "couplers": [{"stiffness": 40.0, "damping": 4e-3}, {"stiffness": 90.0, "damping": 6e-3}],
             "damping": [2e-3, 0.0, 1e-3]}
    truth, data = synthetic(chain, (5.0, 2000.0), 2e-4, seed=0)
    res = fit(data, Space(3), units="SI")
    wm = ChainModel(truth).modal_frequencies_rad_s()[1:]
    np.testing.assert_allclose(res.modal_frequencies_rad_s[1:], wm, rtol=0.01)
    for k in ("inertias[0]", "inertias[1]", "inertias[2]", "couplers[0].stiffness", "couplers[1].stiffness"):
        assert abs(res.values[k] / values_of(truth, Space(3))[k] - 1) < 0.02, k


def _rig_like(seed=0):
    mp = to_mapping(load("lofaro2008"))
    mp["motor"]["drive_pole_rad_s"] = 70.0
    truth, data = synthetic(mp, (10.0, 400.0), 4e-3, seed=seed, input="duty", delay_s=3.4e-3, grid=30, per_feature=5)
    fixed = {f"motor.{k}": getattr(truth.motor, k) for k in ELECTRICS}
    return truth, data, fixed


def test_duty_input_drive_pole_and_delay_found():
    truth, data, fixed = _rig_like()
    res = fit(data, Space(2, "duty", drive_pole=True, delay=True), units="oz-in", fixed=fixed)
    assert abs(res.values["motor.drive_pole_rad_s"] / 70.0 - 1) < 0.05
    assert abs(res.values["delay_s"] / 3.4e-3 - 1) < 0.05
    mt, mf = ChainModel(truth), res.model("torque")
    assert abs(mf.w_ar_rad_s / mt.w_ar_rad_s - 1) < 5e-3 and abs(mf.w_r_rad_s / mt.w_r_rad_s - 1) < 5e-3
    # the file it writes loads as a parameter set with the pole and the delay
    p = res.drive_params
    assert p.motor.drive_pole_rad_s == pytest.approx(res.values["motor.drive_pole_rad_s"])
    assert res.mapping()["delay_s"] == pytest.approx(res.values["delay_s"])


@pytest.mark.parametrize("extra, named", [
    (("motor.torque_constant",), {"motor.torque_constant", "inertias[0]", "inertias[1]"}),
    (("motor.resistance", "motor.inductance"), {"motor.resistance", "motor.inductance"}),
])
def test_unidentifiable_electrics_refused_naming_them(extra, named):
    _, data, fixed = _rig_like()
    with pytest.raises(FitError, match="cannot separate") as err:
        fit(data, Space(2, "duty", drive_pole=True, delay=True), units="oz-in", fixed=fixed, free_extra=extra)
    assert all(n in str(err.value) for n in named), str(err.value)


def test_one_more_electrical_parameter_is_identifiable():
    truth, data, fixed = _rig_like()
    res = fit(data, Space(2, "duty", drive_pole=True, delay=True), units="oz-in", fixed=fixed,
              free_extra=("motor.back_emf",))
    ke = truth.motor.back_emf
    assert abs(res.values["motor.back_emf"] - ke) < 3 * res.std["motor.back_emf"] and res.std["motor.back_emf"] < 0.1 * ke
