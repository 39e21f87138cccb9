"""The sampled model the fit uses (ChainModel.sampled): the exact ZOH, with an exact fractional input delay."""
import dataclasses

import numpy as np
import pytest

from torsion.fit.response import sampled_response
from torsion.fr.compare import model_response
from torsion.model import ChainModel
from torsion.params import load


@pytest.fixture(scope="module")
def duty_model():
    p = load("lofaro2008")
    return ChainModel(p.with_motor(dataclasses.replace(p.motor, drive_pole_rad_s=70.0)), "duty")


def delayed(model, tau):
    return ChainModel(model.params.replace(delay_s=tau), model.input)


def test_no_delay_is_the_zoh_model_of_python_control(duty_model):
    w = np.logspace(1, np.log10(700), 40)
    a = sampled_response(duty_model, w, 4e-3)
    b = model_response(duty_model, w, dt_s=4e-3)
    assert np.max(np.abs(a / b - 1)) < 1e-9
    acc = "acceleration[0]"   # an output with feedthrough
    assert np.max(np.abs(sampled_response(duty_model, w, 4e-3, output=acc)
                         / model_response(duty_model, w, output=acc, dt_s=4e-3) - 1)) < 1e-9


@pytest.mark.parametrize("output", ["position[0]", "acceleration[0]"])
def test_whole_sample_delay_is_z_to_the_minus_d(duty_model, output):
    w = np.logspace(1, np.log10(700), 40)
    a = sampled_response(delayed(duty_model, 2 * 4e-3), w, 4e-3, output=output)
    b = model_response(duty_model, w, output=output, dt_s=4e-3, delay_samples=2)
    assert np.max(np.abs(a / b - 1)) < 1e-9


@pytest.mark.parametrize("delay_s", [1.2e-3, 5.6e-3])
def test_fractional_delay_matches_a_time_domain_simulation(duty_model, delay_s):
    """A held command applied tau late (tau on a grid 20x finer than dt), integrated exactly on that
    grid and sampled at the periods: the lock-in over whole periods of the simulated steady state
    equals the modified-z response (and the shortcut e^{-j w tau} on the ZOH response does not)."""
    dt, sub = 4e-3, 20
    h = dt / sub
    lag = int(round(delay_s / h))
    mdl = delayed(duty_model, lag * h)
    dd = duty_model.discretize(h)
    c = duty_model.C[0]
    for w in (2 * np.pi / (dt * 50), 2 * np.pi / (dt * 12)):      # 31.4 and 131 rad/s
        n_per, periods = int(round(2 * np.pi / (w * dt))), 24
        k = np.arange(n_per * periods)
        u = np.cos(w * k * dt)
        x = np.zeros(duty_model.n_states)
        y = np.empty(k.size)
        for j in range(k.size * sub):
            if j % sub == 0:
                y[j // sub] = c @ x
            i_cmd = (j - lag) // sub           # the command in force at fine step j
            x = dd.Ad @ x + dd.Bd * (u[i_cmd] if i_cmd >= 0 else 0.0)
        last = slice(k.size - 4 * n_per, k.size)   # 4 periods of steady state
        e = np.exp(-1j * w * k[last] * dt)
        G_sim = (y[last] @ e) / (u[last] @ e)
        G = sampled_response(mdl, [w], dt)[0]
        assert abs(G_sim / G - 1) < 1e-6, (w, G_sim, G)
        assert abs(model_response(duty_model, [w], dt_s=dt)[0] * np.exp(-1j * w * lag * h) / G - 1) > 1e-6


def test_delay_is_a_parameter_key():
    from torsion.params import ParameterError, from_mapping, to_mapping
    m = to_mapping(load("lofaro2008"))
    assert from_mapping({**m, "delay_s": 3.4e-3}).delay_s == 3.4e-3
    assert to_mapping(from_mapping({**m, "delay_s": 3.4e-3}))["delay_s"] == 3.4e-3
    assert "delay_s" not in to_mapping(load("lofaro2008"))
    with pytest.raises(ParameterError, match="delay_s"):
        from_mapping({**m, "delay_s": -1.0})


def test_plant_sim_applies_the_delay(duty_model):
    """PlantSim of a delayed set at dt equals the undelayed plant stepped 20x finer with the
    commands shifted by the delay (held over [t_k + tau, t_(k+1) + tau)), sample for sample."""
    from torsion.sim import PlantSim
    dt, sub, lag = 4e-3, 20, 23                 # tau = 23 x 0.2 ms = 4.6 ms (1 sample + 3 fine steps)
    fast = PlantSim(duty_model, dt / sub)
    slow = PlantSim(delayed(duty_model, lag * dt / sub), dt)
    u = np.sin(np.arange(200) * 0.37) * 0.1
    for k in range(u.size):
        assert abs(slow.measurement().position[0] - fast.measurement().position[0]) < 1e-12 + 1e-9 * abs(
            fast.measurement().position[0]), k
        slow.step(u[k])
        for j in range(sub):
            i_cmd = (k * sub + j - lag) // sub
            fast.step(u[i_cmd] if i_cmd >= 0 else 0.0)
    assert slow.measurement().voltage == pytest.approx(u[(u.size * sub - lag) // sub] * duty_model.params.motor.supply_voltage)


@pytest.mark.parametrize("delay_s", [4e-3, 2.6e-3])
def test_closed_loop_of_a_delayed_plant(duty_model, delay_s):
    """torsion closed-loop's sampled loop of a set with delay_s, against python-control: the plant
    z^-1-delayed (one whole sample) / its modified-z response (fractional), closed around the law's
    LTI, T = P K_r / (1 - P K_y), evaluated at z = exp(j w dt)."""
    import control

    from torsion.laws.closed_loop import sampled_loop
    from torsion.laws.notch import NotchLaw
    dt = 4e-3
    law = NotchLaw(kp=0.02, w0_rad_s=201.4, mode="duty")
    loop = sampled_loop(delayed(duty_model, delay_s), law, dt)
    w = np.logspace(0.5, 2.7, 30)
    P = sampled_response(delayed(duty_model, delay_s), w, dt)
    k = law.lti(dt)
    K = control.ss(k.A, k.B, k.C, k.D, dt) if k.n_states else None
    Kw = np.array([np.asarray(K(np.exp(1j * x * dt))).reshape(-1) for x in w])   # [from reference, from th_a]
    T = P * Kw[:, 0] / (1 - P * Kw[:, 1])
    assert np.max(np.abs(loop.response(w) / T - 1)) < 1e-8
    if delay_s == 4e-3:     # one whole sample: the plain ZOH plant times z^-1
        P1 = model_response(duty_model, w, dt_s=dt) * np.exp(-1j * w * dt)
        assert np.max(np.abs(P / P1 - 1)) < 1e-9
