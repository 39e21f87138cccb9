"""Shared fixtures of the frequency-response tests: the lofaro2008 model and one open-loop sweep.

Not a conftest.py: a second conftest module would shadow tests/conftest.py for suites that
`from conftest import ...`. Test modules import these fixtures by name."""
import functools

import pytest

from torsion.fr import SweepPlan, gains_for
from torsion.fr.simulate import simulate_sweep
from torsion.model import ChainModel
from torsion.params import load

DT_S = 1e-3


@functools.cache
def _lofaro():
    p = load("lofaro2008")
    return p, ChainModel(p, "torque")


@functools.cache
def _open_loop_sweep():
    p, model = _lofaro()
    plan = SweepPlan(dt_s=DT_S, w_min_rad_s=20.0, w_max_rad_s=1000.0, points_per_decade=20, amplitude=0.05)
    result, rec = simulate_sweep(model, plan, loop=gains_for(p, 20.0), record=True)
    return plan, result, rec


@pytest.fixture(scope="session")
def lofaro():
    return _lofaro()


@pytest.fixture(scope="session")
def open_loop_sweep():
    """lofaro2008, th_a/T, 20..1000 rad/s, 20 points/decade, refined, with the weak loop (computed once)."""
    return _open_loop_sweep()
