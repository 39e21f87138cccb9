"""Every law: dt <= 0 rejected; a non-finite input gives NaN and leaves the state as it was."""
import math

import numpy as np
import pytest

from torsion.errors import LawError
from torsion.laws import LAWS, Measurement, Reference, build_law

CONFIGS = {
    "p": {"law": "p", "kp": 0.3, "kd": 0.01},
    "notch": {"law": "notch", "kp": 0.3},
    "lowpass": {"law": "lowpass", "kp": 0.3},
    "re": {"law": "re"},
    "re_digital": {"law": "re_digital"},
    "smc": {"law": "smc"},
    "modal": {"law": "modal", "params": "whalley2000"},
}


def _meas(k: int) -> Measurement:
    t = k * 1e-3
    return Measurement.of([0.01 * math.sin(30 * t), 0.008 * math.sin(30 * t - 0.2)],
                          [0.3 * math.cos(30 * t), 0.24 * math.cos(30 * t - 0.2)], [0.0, 0.0],
                          current=0.1 * math.cos(30 * t))


def _ref(k: int) -> Reference:
    t = k * 1e-3
    return Reference(0.02 * math.sin(5 * t), 0.1 * math.cos(5 * t), -0.5 * math.sin(5 * t))


def test_every_law_is_covered():
    assert set(CONFIGS) == set(LAWS)


@pytest.mark.parametrize("name", LAWS)
@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf])
def test_bad_dt_rejected(name, dt):
    law = build_law(CONFIGS[name])
    with pytest.raises(LawError, match="dt_s must be > 0"):
        law.step(_meas(0), _ref(0), dt)


@pytest.mark.parametrize("name", LAWS)
@pytest.mark.parametrize("where", ["position", "velocity", "current", "reference"])
def test_non_finite_input_does_not_corrupt_state(name, where):
    a, b = build_law(CONFIGS[name]), build_law(CONFIGS[name])
    for k in range(50):
        ua, ub = a.step(_meas(k), _ref(k), 1e-3), b.step(_meas(k), _ref(k), 1e-3)
        assert ua == ub
    bad_m, bad_r = _meas(50), _ref(50)
    if where == "reference":
        bad_r = Reference(math.nan, bad_r.velocity, bad_r.acceleration)
    elif where == "current":
        bad_m = Measurement(bad_m.position, bad_m.velocity, bad_m.acceleration, math.nan)
    else:
        arr = getattr(bad_m, where).copy()
        arr[0] = math.inf
        bad_m = Measurement(**{**bad_m.__dict__, where: arr})
    needed = {"position": "position[0]", "velocity": "velocity[0]", "current": "current",
              "reference": "reference.position"}[where] in a.needs
    u_bad = a.step(bad_m, bad_r, 1e-3)
    if needed:
        assert math.isnan(u_bad)
    else:  # the law does not read that signal: it must simply ignore it
        assert math.isfinite(u_bad)
        b.step(_meas(50), _ref(50), 1e-3)
    for k in range(51, 120):  # the law that saw NaN continues exactly as the twin that did not
        ua, ub = a.step(_meas(k), _ref(k), 1e-3), b.step(_meas(k), _ref(k), 1e-3)
        assert math.isfinite(ua)
        if needed:
            assert ua == pytest.approx(ub, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("name", ["notch", "lowpass"])
def test_filters_redesigned_per_period(name):
    law = build_law(CONFIGS[name])
    a, b = law.lti(1e-3), law.lti(1e-4)
    assert law.lti(1e-3) is a, "per-dt design must be cached"
    assert not np.allclose(a.A, b.A)


def test_unknown_config_key_is_named():
    with pytest.raises(LawError, match=r"unknown parameter\(s\) \['kpp'\]"):
        build_law({"law": "p", "kpp": 1.0})
    with pytest.raises(LawError, match="law must be one of"):
        build_law({"law": "pid"})


def test_p_arithmetic():
    law = build_law({"law": "p", "kp": 2.0, "kd": 0.5})
    u = law.step(Measurement.of([0.1, 0.0], [1.0, 0.0]), Reference(0.3, 0.2, 0.0), 1e-3)
    assert u == pytest.approx(2.0 * (0.3 - 0.1) + 0.5 * (0.2 - 1.0), rel=1e-15)


#: every float key of every law written as an integer, as a ROS user writes 1 for 1.0 (notch_width < 1:
#: as the float literal YAML 1.1 reads as a string)
WHOLE = {
    "p": {"law": "p", "kp": 1, "kd": 0},
    "notch": {"law": "notch", "kp": 1, "kd": 0, "notch_w_rad_s": 400, "notch_width": "4e-2", "notch_depth": 0, "period_s": "1e-3"},
    "lowpass": {"law": "lowpass", "kp": 1, "kd": 0, "cutoff_w_rad_s": 200},
    "re": {"law": "re", "velocity_gain": 20, "current_gain": 0, "input_gain": 200, "kp": 0},
    "re_digital": {"law": "re_digital", "period_s": 0, "delay_s": 0, "velocity_gain": 20, "current_gain": 0,
                   "input_gain": 200, "kp": 0, "drive_pole_rad_s": 0, "encoder_resolution_rad": [1, 1],
                   "observer_input_noise": 1, "observer_torque_noise": 1, "min_damping": 0},
    "smc": {"law": "smc", "eta": 1, "lam": 30000, "phi": 1, "j_min": 0, "j_max": 0, "damping": 0},
    "modal": {"law": "modal", "params": "whalley2000", "gamma": [-1, -3], "decay_1_s": 1},
    "modal_h": {"law": "modal", "params": "whalley2000", "design": False, "H": [2, 1], "input_gain": 100,
                "drive_damping": 0},
}


def _as(cfg: dict, conv) -> dict:
    return {k: v if k in ("law", "params", "design") else [conv(x) for x in v] if isinstance(v, list) else conv(v)
            for k, v in cfg.items()}


@pytest.mark.parametrize("case", WHOLE)
def test_integer_and_float_literal_values_accepted(case):
    """``kp: 1`` (an int) and ``23e-4`` (a string to YAML 1.1) configure the same law as the floats."""
    cfg = WHOLE[case]
    as_float = build_law(_as(cfg, float))
    as_int = build_law(cfg)
    as_str = build_law(_as(cfg, lambda v: f"{float(v):e}"))
    for k in range(30):
        u = as_float.step(_meas(k), _ref(k), 1e-3)
        assert math.isfinite(u)
        assert as_int.step(_meas(k), _ref(k), 1e-3) == u and as_str.step(_meas(k), _ref(k), 1e-3) == u


def test_whole_number_cases_cover_every_float_key():
    from torsion.laws import LAW_KEYS

    for name in LAWS:
        covered = set().union(*(c for c in WHOLE.values() if c["law"] == name))
        floats = {k for k, (d, _) in LAW_KEYS[name].items()
                  if isinstance(d, float) or (isinstance(d, list) and isinstance(d[0], float))}
        assert floats <= covered, (name, floats - covered)


def test_non_number_values_refused_in_one_line():
    with pytest.raises(LawError, match=r"^parameter 'kp' must be a number, got 'abc'$"):
        build_law({"law": "p", "kp": "abc"})
    with pytest.raises(LawError, match=r"^parameter 'kp' must be a number, got True$"):
        build_law({"law": "p", "kp": True})
    with pytest.raises(LawError, match=r"^parameter 'gamma\[1\]' must be a number, got 'x'$"):
        build_law({"law": "modal", "params": "whalley2000", "gamma": [-1, "x"]})
    with pytest.raises(LawError, match=r"^gain 'kp' must be finite, got inf$"):
        from torsion.laws.p import PLaw
        PLaw(float("inf"))
