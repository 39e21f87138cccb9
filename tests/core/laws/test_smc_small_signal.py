"""SMC linearized in its boundary layer (SMCLaw.linearized): the small-signal limit of the sampled law,
and the predicted closed loop that torsion bode draws against a measured SMC sweep."""
import numpy as np

from torsion.fr import SweepPlan
from torsion.fr.simulate import simulate_sweep
from torsion.laws import build_law
from torsion.laws.base import Measurement, Reference
from torsion.laws.closed_loop import sampled_loop
from torsion.model import ChainModel
from torsion.params import load

DT = 1e-4


def _smc():
    return build_law({"law": "smc", "params": "lofaro2008"})


def test_linearized_law_is_the_small_signal_limit():
    smc = _smc()
    lin = smc.linearized()
    rng = np.random.default_rng(3)
    for scale in (1e-8, 1e-10):
        errs = []
        for _ in range(20):
            v = rng.normal(size=5) * scale
            meas, ref = Measurement.of([v[3], 0.0], [v[4], 0.0]), Reference(v[0], v[1], v[2])
            smc.reset()
            a, b = smc.step(meas, ref, DT), lin.step(meas, ref, DT)
            errs.append(abs(a - b) / abs(a))
        # what is left is the (beta - 1) |u_hat| part of Q: it vanishes in proportion to the signal
        assert max(errs) < 2e-2 * scale / 1e-8


def test_prediction_matches_a_small_amplitude_sweep_of_the_nonlinear_law():
    model = ChainModel(load("lofaro2008"))
    w = (50.0, 141.0, 300.0)
    plan = SweepPlan(dt_s=DT, frequencies_rad_s=w, amplitude=1e-5, settle_periods=4.0, settle_s=0.05,
                     measure_periods=4, refine=False, injection="reference")
    res, _ = simulate_sweep(model, plan, controller=_smc())
    a = res.arrays()
    loop = sampled_loop(model, _smc().linearized(), DT)
    assert loop.stable
    pred = loop.response(a["w_rad_s"], derivatives=True)
    np.testing.assert_allclose(a["gain_db"], 20 * np.log10(np.abs(pred)), atol=0.01)
    dph = (a["phase_deg"] - np.degrees(np.angle(pred)) + 180) % 360 - 180
    assert np.max(np.abs(dph)) < 0.1
