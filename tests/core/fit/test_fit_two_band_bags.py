"""The walkthrough's fit step on two lockstep bags of the walkthrough's rig, each at its own period.

The emulated "unknown" rig (torsion_rig_driver/config/unknown_rig.yaml) with a 4 ms input delay (the
host's latency) swept in duty as the README's walkthrough sweeps it (20-110 rad/s with 6 periods,
110-270 rad/s with 40, 20 points a decade, amplitude 0.05, the analyzer's weak PD loop), by the
analyzer's own sweep machine on the plant stepper, one band at 8.21 ms and one at 7.99 ms (the
issue's two achieved periods: refused before, "differ by more than 2 %"); written as bags and
recomputed from their raw signals as torsion fit reads any bag. Noise-free, so the floors of the
rig walkthrough (J_a, J_L, K_c 3 %, the pole 10 %, w_ar and w_r 1 %) are met with room: the test is
of the offline path (bags, own periods, delay across them), not of the rig's timing.
"""
import dataclasses
import warnings

import pytest

from torsion.fit import Space, fit, load
from torsion.fit.data import merge
from torsion.fr import SweepPlan, gains_for
from torsion.fr.offline import write_recording_bag
from torsion.fr.simulate import simulate_sweep
from torsion.model import ChainModel
from torsion.params import load as load_params
from torsion_testing import ROOT

ELECTRICS = ("resistance", "inductance", "back_emf", "torque_constant", "supply_voltage")
BANDS = (("low", 20.0, 110.0, 6, 0.00821149), ("high", 110.0, 270.0, 40, 0.00799321))


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    truth = load_params(ROOT / "torsion_rig_driver" / "config" / "unknown_rig.yaml").replace(delay_s=4.0e-3)
    out = []
    for name, lo, hi, periods, dt in BANDS:
        with warnings.catch_warnings():     # 270 rad/s is above half the Nyquist: the rig's own band
            warnings.filterwarnings("ignore", "sweep reaches")
            plan = SweepPlan(dt_s=dt, w_min_rad_s=lo, w_max_rad_s=hi, points_per_decade=20, amplitude=0.05,
                             measure_periods=periods, settle_s=0.5, settle_periods=2.0, refine=False)
        _, rec = simulate_sweep(ChainModel(truth, "duty"), plan, record=True,
                                loop=gains_for(load_params("lofaro2008"), 30.0, input="duty"))
        path = tmp_path_factory.mktemp(name) / "bag"
        write_recording_bag(rec, path, dt_s=dt)
        out.append(path)
    return truth, out


def test_two_bands_at_their_own_periods_give_the_rig(bags):
    truth, paths = bags
    parts = [load(p) for p in paths]
    assert [d.dt_s for d in parts] == pytest.approx([b[4] for b in BANDS], rel=1e-9)
    # write_recording_bag writes its Commands in torque mode; the sweep drove the duty
    data = dataclasses.replace(merge(parts), input="duty")
    fixed = {f"motor.{k}": getattr(truth.motor, k) for k in ELECTRICS}
    res = fit(data, Space(2, "duty", drive_pole=True, delay=True), units="oz-in", fixed=fixed)
    mt, mf = ChainModel(truth), res.model("torque")
    got = {"J_a": (res.values["inertias[0]"], 0.0023, 0.03), "J_L": (res.values["inertias[1]"], 0.0041, 0.03),
           "K_c": (res.values["couplers[0].stiffness"], 62.0, 0.03),
           "pole": (res.values["motor.drive_pole_rad_s"], 70.0, 0.10), "delay": (res.values["delay_s"], 4.0e-3, 0.05),
           "w_ar": (mf.w_ar_rad_s, mt.w_ar_rad_s, 0.01), "w_r": (mf.w_r_rad_s, mt.w_r_rad_s, 0.01)}
    for k, (v, t, floor) in got.items():
        print(f"{k}: {v:.6g} truth {t:.6g} ({100 * (v / t - 1):+.3f} %, floor {100 * floor:g} %)")
        assert abs(v / t - 1) < floor, k
    assert res.data.left_out == ()
