"""Issue 18 item 5: a torque-commanded drive whose current loop applies the torque through a
first-order lag p_T/(s + p_T) (``torque_lag_rad_s``), and/or a delay (``delay_s``): the model (one
more state), the plant stepper (PlantSim, which the plant node and the emulator run), the
closed-loop prediction, and ``torsion fit --input torque --drive-pole --delay``."""
import json

import control
import numpy as np
import pytest
from synth import SETS, refined_grid, synthetic

from torsion.cli import main
from torsion.errors import ParameterError
from torsion.fit import Space
from torsion.laws import Reference, build_law
from torsion.laws.closed_loop import sampled_loop
from torsion.laws.simulate import simulate
from torsion.model import ChainModel
from torsion.params import from_mapping, to_mapping
from torsion.sim import PlantSim

SERVO, BAND, DT = SETS["servo-si"]
LAG = 400.0          # rad/s: the current loop's bandwidth, between w_ar (122) and w_r (274) x 1.5 of the servo set


def test_the_parameter_file_key_is_checked_and_round_trips():
    p = from_mapping({**SERVO, "torque_lag_rad_s": LAG})
    assert p.torque_lag_rad_s == LAG and from_mapping(to_mapping(p)).torque_lag_rad_s == LAG
    with pytest.raises(ParameterError, match="torque_lag_rad_s"):
        from_mapping({**SERVO, "torque_lag_rad_s": 0.0})
    with pytest.raises(ParameterError, match="torque_lag_rad_s"):
        from_mapping({**SERVO, "torque_lag_rad_s": "fast"})


def test_model_is_the_mechanics_times_the_lag():
    plain, lagged = ChainModel(from_mapping(SERVO)), ChainModel(from_mapping({**SERVO, "torque_lag_rad_s": LAG}))
    assert lagged.n_states == plain.n_states + 1
    w = np.logspace(0, 4, 200)
    for out in ("position[0]", "position[1]", "velocity[0]", "torque", "acceleration[0]"):
        want = plain.frequency_response(w, out) * LAG / (1j * w + LAG)
        np.testing.assert_allclose(lagged.frequency_response(w, out), want, rtol=1e-7, err_msg=out)  # solve rounding
    assert np.allclose(lagged.D[:, 0], 0.0)          # the lag takes the feedthrough away (acceleration, torque)


@pytest.mark.parametrize("delay_s", [0.0, 3.0e-3])
def test_plant_stepper_matches_the_transfer_function(delay_s):
    """PlantSim (exact ZOH of the model, the delay by the modified z-transform) against python-control's
    ZOH of th_a/T = G(s) p/(s + p) e^{-s delay} on a random held torque: the same samples."""
    p = from_mapping({**SERVO, "torque_lag_rad_s": LAG, "delay_s": delay_s})
    mdl = ChainModel(p)
    plain = ChainModel(from_mapping(SERVO)).tf("position[0]")
    g = plain * control.tf([LAG], [1.0, LAG])
    d = int(round(delay_s / DT))
    assert abs(delay_s - d * DT) < 1e-12               # a whole number of samples: control's ZOH can take it
    gd = control.c2d(g, DT, "zoh") * control.tf([1.0], [1.0] + [0.0] * d, DT)
    u = np.random.default_rng(3).normal(0, 1e-3, 600)
    sim = PlantSim(mdl, DT)
    y = []
    for uk in u:
        y.append(sim.measurement().position[0])
        sim.step(uk)
    _, want = control.forced_response(gd, np.arange(u.size) * DT, u)
    np.testing.assert_allclose(y, want, rtol=1e-6, atol=1e-9 * np.max(np.abs(want)))
    sim.hold(0.0, enabled=False)                     # a disabled drive applies no torque: the lag state is zeroed
    sim.advance(1)
    assert sim.x[2 * p.m] == 0.0 and sim.measurement().torque == 0.0


def test_closed_loop_prediction_runs_the_lag():
    """torsion.laws.closed_loop on the model with the lag: its predicted response is the lockstep run's
    (PlantSim + the law), and differs from the loop without the lag by more than the run's error."""
    p = from_mapping({**SERVO, "torque_lag_rad_s": LAG})
    law = build_law({"law": "p", "kp": 0.5, "kd": 0.004})
    loop = sampled_loop(ChainModel(p), law, DT)
    assert loop.stable
    w, steps = 60.0, 20000
    run = simulate(ChainModel(p), law, DT, steps, lambda t: Reference(position=1e-3 * np.sin(w * t),
                                                                      velocity=1e-3 * w * np.cos(w * t)))
    t, y = run["t_s"][steps // 2:], run["position"][steps // 2:, 0]
    M = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    a, b, _ = np.linalg.lstsq(M, y, rcond=None)[0]
    measured = (a + 1j * b) / 1e-3
    predicted = loop.response(w, derivatives=True)[0]
    without = sampled_loop(ChainModel(from_mapping(SERVO)), law, DT).response(w, derivatives=True)[0]
    assert abs(measured / predicted - 1) < 1e-3
    assert abs(without / predicted - 1) > 10 * abs(measured / predicted - 1)


def test_fit_identifies_the_torque_lag_and_delay(tmp_path, capsys):
    """The servo set behind a 400 rad/s current loop and a 0.6 ms delay, 60 points with 0.1 dB / 1 deg of
    noise, written as a bode.json and fitted by the CLI: the lag within 5 %, the delay within 5 %, the
    inertias and the stiffness within 2 %, each within 3 standard errors."""
    mp = {**SERVO, "torque_lag_rad_s": LAG}
    truth, data = synthetic(mp, BAND, DT, seed=4, delay_s=0.6e-3, w=refined_grid(ChainModel(from_mapping(SERVO)), BAND))
    pts = [{"w_rad_s": float(w), "gain_db": float(g), "phase_deg": float(ph)}
           for w, g, ph in zip(data.w_rad_s, data.gain_db, data.phase_deg)]
    (tmp_path / "bode.json").write_text(json.dumps({"injection": "plant_input", "dt_s": DT, "units": "SI",
                                                    "input": "torque", "points": pts}))
    assert main(["fit", str(tmp_path / "bode.json"), "--structure", "two-inertia", "--input", "torque",
                 "--drive-pole", "--delay", "--out", str(tmp_path / "fit"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    got = {"torque_lag_rad_s": doc["drive_pole_rad_s"], "delay_s": doc["delay_s"],
           "inertias[0]": doc["params"]["inertias"][0], "inertias[1]": doc["params"]["inertias"][1],
           "couplers[0].stiffness": doc["params"]["couplers"][0]["stiffness"]}
    std = {"torque_lag_rad_s": doc["std"]["torque_lag_rad_s"], "delay_s": doc["std"]["delay_s"],
           "inertias[0]": doc["std"]["inertias"][0], "inertias[1]": doc["std"]["inertias"][1],
           "couplers[0].stiffness": doc["std"]["couplers"][0]["stiffness"]}
    want = {"torque_lag_rad_s": LAG, "delay_s": 0.6e-3, "inertias[0]": 2.0e-4, "inertias[1]": 8.0e-4,
            "couplers[0].stiffness": 12.0}
    for k, t in want.items():
        print(f"{k}: {got[k]:.6g} truth {t:.6g} ({100 * (got[k] / t - 1):+.2f} %), std {std[k]:.3g}")
        assert abs(got[k] / t - 1) < (0.05 if k in ("torque_lag_rad_s", "delay_s") else 0.02), k
        assert abs(got[k] - t) < 3 * std[k], k
    # the file it writes is a parameter set with the lag and the delay, as the plant node loads it
    from torsion.params import load
    p = load(tmp_path / "fit" / "fit.yaml")
    assert p.torque_lag_rad_s == pytest.approx(got["torque_lag_rad_s"]) and p.delay_s == pytest.approx(got["delay_s"])
    assert Space(2, "torque", drive_pole=True).canonical("p") == "torque_lag_rad_s"
