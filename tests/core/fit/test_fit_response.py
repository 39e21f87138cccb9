"""The fit's model response: the exact ZOH of torsion.model, with an exact fractional input delay."""
import numpy as np
import pytest

from torsion.fit.response import sampled_response
from torsion.fr.compare import model_response
from torsion.model import ChainModel
from torsion.params import load


@pytest.fixture(scope="module")
def duty_model():
    p = load("lofaro2008")
    return ChainModel(p.with_motor(p.motor.__class__(**{**p.motor.__dict__, "drive_pole_rad_s": 70.0})), "duty")


def test_no_delay_is_the_zoh_model_of_python_control(duty_model):
    w = np.logspace(1, np.log10(700), 40)
    a = sampled_response(duty_model, w, 4e-3)
    b = model_response(duty_model, w, dt_s=4e-3)
    assert np.max(np.abs(a / b - 1)) < 1e-9


def test_whole_sample_delay_is_z_to_the_minus_d(duty_model):
    w = np.logspace(1, np.log10(700), 40)
    a = sampled_response(duty_model, w, 4e-3, delay_s=2 * 4e-3)
    b = model_response(duty_model, w, dt_s=4e-3, delay_samples=2)
    assert np.max(np.abs(a / b - 1)) < 1e-9


@pytest.mark.parametrize("delay_s", [1.3e-3, 5.7e-3])
def test_fractional_delay_matches_a_time_domain_simulation(duty_model, delay_s):
    """A held command applied tau late (tau on a grid 20x finer than dt), integrated exactly on that
    grid and sampled at the periods: the lock-in over whole periods of the simulated steady state
    equals the modified-z response."""
    dt, sub = 4e-3, 20
    for w in (2 * np.pi / (dt * 50), 2 * np.pi / (dt * 12)):      # 31.4 and 131 rad/s
        h = dt / sub
        dd = duty_model.discretize(h)
        lag = int(round(delay_s / h))
        n_per = int(round(2 * np.pi / (w * dt)))
        periods = 24
        k = np.arange(n_per * periods)
        u = np.cos(w * k * dt)
        x = np.zeros(duty_model.n_states)
        y = np.empty(k.size)
        c = duty_model.C[0]
        for j in range(k.size * sub):
            if j % sub == 0:
                y[j // sub] = c @ x
            i_cmd = (j - lag) // sub           # the command in force at fine step j
            x = dd.Ad @ x + dd.Bd * (u[i_cmd] if i_cmd >= 0 else 0.0)
        last = slice(k.size - 4 * n_per, k.size)   # 4 periods of steady state
        e = np.exp(-1j * w * k[last] * dt)
        G_sim = (y[last] @ e) / (u[last] @ e)
        G = sampled_response(duty_model, [w], dt, delay_s=lag * h)[0]
        assert abs(G_sim / G - 1) < 1e-6, (w, G_sim, G)
        # the first-order shortcut e^{-j w tau} on the ZOH response is measurably worse here
        assert abs(model_response(duty_model, [w], dt_s=dt)[0] * np.exp(-1j * w * lag * h) / G - 1) > 1e-6
