"""Reference numbers (docs/model.md) and the ZOH discretization."""
import numpy as np
import pytest
import scipy.integrate
from numpy.testing import assert_allclose

from torsion import params
from torsion.errors import ModelError, ParameterError
from torsion.model import ChainModel


def coeffs(tf):
    return np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)


def rel_close(actual, expected, rtol):
    """Compare coefficient lists; exact zeros in the reference must be exact zeros."""
    assert len(actual) == len(expected), (actual, expected)
    for a, e in zip(actual, expected):
        if e == 0:
            assert a == 0, (actual, expected)
        else:
            assert abs(a - e) <= rtol * abs(e), (a, e)


@pytest.mark.parametrize("spec, inp, num, den", [
    ("lofaro2008", "torque", [434.8, 658.8, 7.246e6], [1, 3.689, 4.058e4, 0, 0]),                 # Eq. 23
    ("lofaro2008", "voltage", [3.122e6, 4.730e6, 5.203e10], [1, 455, 1.755e5, 1.852e7, 2.221e9, 0]),  # Eq. 36
    ("lofaro2008-damped", "torque", [434.8, 1.383e4, 7.246e6], [1, 65.3, 4.164e4, 1.246e6, 0]),  # Eq. 64
])
def test_transfer_functions_match_spec(spec, inp, num, den):
    n, d = coeffs(ChainModel(params.load(spec), inp).tf(0))
    # docs/model.md prints 4 significant digits: 0.1 % of the printed value is the honest bound.
    rel_close(n, num, 1e-3)
    rel_close(d, den, 1.5e-3)


def test_poles_and_frequencies():
    mdl = ChainModel(params.load("lofaro2008"))
    poles = np.roots(coeffs(mdl.tf(0))[1])
    osc = poles[np.abs(poles.imag) > 1]
    assert_allclose(sorted(osc.imag), [-201.436, 201.436], rtol=1e-3)
    assert_allclose(osc.real, [-1.8445, -1.8445], rtol=1e-3)
    assert np.sum(np.abs(poles) < 1e-9) == 2          # double pole at the origin
    assert abs(mdl.w_ar_rad_s - 129.10) < 0.01
    assert abs(mdl.w_r_rad_s - 201.44) < 0.01
    assert abs(mdl.gain_separation_db - 7.73) < 0.005
    pd = mdl.peak_dip()
    assert abs(pd["peak_to_dip_db"] - 64.17) < 0.05
    assert abs(pd["peak_db"] - (-9.25)) < 0.01
    assert abs(pd["dip_db"] - (-73.42)) < 0.01


def test_modal_frequencies_of_two_inertia_chain():
    mdl = ChainModel(params.load("lofaro2008"))
    assert_allclose(mdl.modal_frequencies_rad_s(), [0.0, mdl.w_r_rad_s], atol=1e-9)


@pytest.mark.parametrize("spec, inp", [("lofaro2008", "torque"), ("lofaro2008", "voltage"),
                                       ("lofaro2008-damped", "duty"), ("whalley2000", "torque")])
def test_zoh_equals_continuous_solution_at_samples(spec, inp):
    """Piecewise-constant input: discrete states equal the ODE solution at t_k (1e-9 rel)."""
    mdl = ChainModel(params.load(spec), inp)
    dt = 1e-3 if spec != "whalley2000" else 0.05
    d = mdl.discretize(dt)
    rng = np.random.default_rng(1)
    u = rng.normal(size=25)
    x = np.zeros(mdl.n_states)
    xc = np.zeros(mdl.n_states)
    for uk in u:
        x = d.Ad @ x + d.Bd * uk
        sol = scipy.integrate.solve_ivp(lambda t, y, uk=uk: mdl.A @ y + mdl.B[:, 0] * uk, (0, dt), xc,
                                        method="DOP853", rtol=1e-13, atol=1e-16)
        xc = sol.y[:, -1]
    assert_allclose(x, xc, rtol=1e-9, atol=1e-9 * np.max(np.abs(xc)))


def test_si_conversion_keeps_frequencies():
    p = params.load("lofaro2008")
    a, b = ChainModel(p), ChainModel(p.to_si())
    assert b.params.units == "SI"
    assert_allclose(b.w_r_rad_s, a.w_r_rad_s, rtol=1e-12)
    # rad per N m = rad per oz-in / (N m per oz-in)
    assert_allclose(b.gain_db([150.0]) - a.gain_db([150.0]), [-20 * np.log10(params.OZ_IN_TO_N_M)], atol=1e-9)


def test_table3_sweep_sets():
    for jl in params.TABLE3_JL:
        p = params.load(f"lofaro2008-jl{jl:g}")
        assert p.inertias == (0.0023, jl) and p.stiffness == (55.0,)
    assert abs(ChainModel(params.load("lofaro2008-jl0.23")).w_ar_rad_s - 15.46) < 0.01


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d.update(colour="red"), r"unknown parameter key\(s\) \['colour'\]"),
    (lambda d: d.pop("units"), "missing parameter key 'units'"),
    (lambda d: d.pop("damping"), "missing parameter key 'damping'"),
    (lambda d: d["inertias"].__setitem__(1, 0.0), r"'inertias\[1\]' must be > 0"),
    (lambda d: d["inertias"].__setitem__(0, -1.0), r"'inertias\[0\]' must be > 0"),
    (lambda d: d["couplers"][0].pop("stiffness"), r"missing parameter key 'couplers\[0\].stiffness'"),
    (lambda d: d["couplers"][0].update(spring=1), r"unknown parameter key\(s\) \['spring'\] in couplers\[0\]"),
    (lambda d: d["motor"].pop("resistance"), "missing parameter key 'motor.resistance'"),
    (lambda d: d["motor"].update(gear=6.75), r"unknown parameter key\(s\) \['gear'\] in motor"),
    (lambda d: d.update(units="imperial"), "parameter 'units' must be one of"),
    (lambda d: d.update(damping=[0.0]), "'damping' must list 2 values"),
    (lambda d: d["inertias"].__setitem__(0, float("nan")), r"'inertias\[0\]' must be finite"),
])
def test_bad_parameter_files_name_the_key(tmp_path, mutate, match):
    data = params.to_mapping(params.load("lofaro2008"))
    mutate(data)
    import yaml
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(ParameterError, match=match):
        params.load(f)


def test_yaml_float_strings_are_numbers(tmp_path):
    """YAML 1.1 (PyYAML) reads 23e-4 as the string '23e-4': a float literal is taken as the number."""
    f = tmp_path / "p.yaml"
    f.write_text("units: oz-in\ninertias: [23e-4, 33e-4]\ncouplers: [{stiffness: 55, damping: 5e-3}]\n"
                 "damping: [0, 0]\nmotor: {resistance: 0.38, inductance: 842e-6, back_emf: 0.042685, "
                 "torque_constant: 6.046}\n")
    import yaml
    assert yaml.safe_load(f.read_text())["inertias"] == ["23e-4", "33e-4"]  # what the parser hands over
    p = params.load(f)
    assert p.inertias == (0.0023, 0.0033) and p.coupler_damping == (0.005,) and p.stiffness == (55.0,)
    assert p.motor.inductance == 842e-6
    ref = params.load("lofaro2008")
    assert ChainModel(p).w_r_rad_s == ChainModel(ref).w_r_rad_s


@pytest.mark.parametrize("text, match", [
    ("inertias: [abc, 33e-4]", r"^parameter 'inertias\[0\]' must be a number, got 'abc'$"),
    ("inertias: [true, 33e-4]", r"^parameter 'inertias\[0\]' must be a number, got True$"),
    ("inertias: [.nan, 33e-4]", r"^parameter 'inertias\[0\]' must be finite"),
    ("inertias: [23e-4, '-1e-3']", r"^parameter 'inertias\[1\]' must be > 0, got -0.001$"),
])
def test_non_numbers_refused_in_one_line(tmp_path, text, match):
    f = tmp_path / "p.yaml"
    f.write_text(f"units: oz-in\n{text}\ncouplers: [{{stiffness: 55, damping: 0}}]\ndamping: [0, 0]\n")
    with pytest.raises(ParameterError, match=match) as info:
        params.load(f)
    assert "\n" not in str(info.value)


def test_voltage_input_needs_motor():
    with pytest.raises(ModelError, match="needs motor electrics"):
        ChainModel(params.load("whalley2000"), "voltage")


def test_core_imports_without_rclpy():
    """The core must never import rclpy (a ROS-free core)."""
    import subprocess
    import sys
    code = ("import sys, importlib, pkgutil\n"
            "class Block:\n"
            "  def find_spec(self, name, path=None, target=None):\n"
            "    if name.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'torsion_msgs', 'torsion_ros'):\n"
            "      raise ImportError('blocked ' + name)\n"
            "sys.meta_path.insert(0, Block())\n"
            "import torsion\n"
            "for m in pkgutil.walk_packages(torsion.__path__, 'torsion.'):\n"
            "  importlib.import_module(m.name)\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr
