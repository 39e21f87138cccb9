"""Campaign specs: every bad key or distribution is a one-line error naming it; plants are
reproducible from the seed and independent of the order of the other parameters."""
from __future__ import annotations

import numpy as np
import pytest

from torsion import campaign
from torsion.campaign.spec import SpecError

BASE = """
seed: 1
params: lofaro2008
samples: 4
parameters:
  inertias[1]: {distribution: uniform, low: -20, high: 20, unit: "%"}
laws:
  - law: p
    dt_s: 1.0e-3
    gains: {kp: 0.3, kd: [0.003, 0.01]}
"""


def test_members_and_units():
    s = campaign.loads(BASE)
    ms = campaign.members(s)
    assert len(ms) == 8                      # 2 gain values x 4 draws
    jl = np.array([m.plant["inertias[1]"] for m in ms[:4]])
    assert np.all((jl >= 0.8 * 0.0033) & (jl <= 1.2 * 0.0033))
    assert [m.plant for m in ms[:4]] == [m.plant for m in ms[4:]]    # same plants for every gain
    # an absolute SI unit is converted to the set's oz-in: 1 kg m^2 = 1 / 0.00706155 oz-in-s^2
    s2 = campaign.loads(BASE.replace('{distribution: uniform, low: -20, high: 20, unit: "%"}',
                                     "{distribution: grid, values: [2.3e-5], unit: kg m^2}"
                                     ).replace("samples: 4\n", ""))
    assert campaign.members(s2)[0].plant["inertias[1]"] == pytest.approx(2.3e-5 / 0.00706155181422604, rel=1e-12)


def test_draws_depend_only_on_seed_and_path():
    a = campaign.members(campaign.loads(BASE))
    more = BASE.replace("parameters:\n", "parameters:\n  couplers[0].stiffness: {distribution: normal, mean: 0, "
                        "std: 5, unit: \"%\"}\n")
    b = campaign.members(campaign.loads(more))
    assert [m.plant["inertias[1]"] for m in a] == [m.plant["inertias[1]"] for m in b]
    c = campaign.members(campaign.loads(BASE.replace("seed: 1", "seed: 2")))
    assert [m.plant for m in a] != [m.plant for m in c]


@pytest.mark.parametrize("change, key", [
    (("seed: 1", "seed: 1\ncolour: red"), "'colour'"),
    (("distribution: uniform", "distribution: gauss"), "parameters.inertias[1].distribution"),
    (("low: -20, high: 20", "low: 20, high: -20"), "parameters.inertias[1]: uniform needs low < high"),
    (('unit: "%"', "unit: kg"), "parameters.inertias[1].unit"),
    (('unit: "%"', "spread: 3"), "parameters.inertias[1]: unknown key 'spread'"),
    (("inertias[1]:", "inertia[1]:"), "unknown parameter path 'inertia[1]'"),
    (("inertias[1]:", "inertias[4]:"), "parameters.inertias[4]: the nominal set 'lofaro2008' has no such parameter"),
    (("seed: 1\n", ""), "seed: missing"),
    (("kd: [0.003, 0.01]", "kq: 1"), "laws[0].gains: unknown key 'kq'"),
    (("kd: [0.003, 0.01]", "kd: fast"), "laws[0].gains {'kd': 'fast', 'kp': 0.3}: "),
    (("law: p", "law: pid"), "laws[0].law"),
    (("dt_s: 1.0e-3", "dt_s: 0"), "key 'laws[0].dt_s' must be > 0"),
    (("samples: 4", "samples: 2.5"), "key 'samples' must be an integer"),
    (("low: -20", "low: lots"), "key 'parameters.inertias[1].low' must be a number, got 'lots'"),
    (("laws:", "figures: {method: analytic}\nlaws:"), None),
])
def test_errors_name_the_key(change, key):
    text = BASE.replace(*change)
    if key is None:
        campaign.loads(text)
        return
    with pytest.raises(SpecError) as e:
        campaign.loads(text)
    msg = str(e.value)
    assert "\n" not in msg and key in msg, msg


def test_analytic_refuses_a_nonlinear_law():
    text = BASE.replace("law: p", "law: smc").replace("gains: {kp: 0.3, kd: [0.003, 0.01]}", "gains: {eta: 0.3}")
    with pytest.raises(SpecError, match=r"figures.method: analytic covers linear laws; laws\[0\] \(smc\)"):
        campaign.loads(text.replace("laws:", "figures: {method: analytic}\nlaws:"))


def test_shipped_specs_load():
    from torsion_testing import ROOT
    t3 = campaign.load(ROOT / "campaigns" / "table3.yaml")
    assert len(campaign.members(t3)) == 7
    rob = campaign.load(ROOT / "campaigns" / "robustness.yaml")
    ms = campaign.members(rob)
    per_law = {le.name: sum(1 for m in ms if m.law == le.name) for le in rob.laws}
    assert sorted(per_law) == sorted(["p", "notch", "lowpass", "re", "smc", "modal"])
    assert set(per_law.values()) == {200}
    assert set(rob.varied) == {"inertias[1]", "couplers[0].stiffness", "couplers[0].damping"}
    for m in ms:          # +-20 % of the nominal J_L, K_c, B_c
        assert 0.8 * 0.0033 <= m.plant["inertias[1]"] <= 1.2 * 0.0033
        assert 0.8 * 55.0 <= m.plant["couplers[0].stiffness"] <= 1.2 * 55.0
        assert 0.8 * 0.005 <= m.plant["couplers[0].damping"] <= 1.2 * 0.005
