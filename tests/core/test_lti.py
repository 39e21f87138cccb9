"""torsion.lti: c (p I - A)^-1 B + d, the one evaluation of a state-space response, against python-control."""
import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from torsion import lti


@pytest.fixture
def system():
    rng = np.random.default_rng(7)
    n, k = 5, 3
    A = rng.normal(size=(n, n)) * 0.3
    B, C, D = rng.normal(size=(n, k)), rng.normal(size=(1, n)), rng.normal(size=(1, k))
    return A, B, C, D


def test_response_matches_python_control_on_the_unit_circle_and_the_imaginary_axis(system):
    A, B, C, D = system
    w, dt = np.geomspace(1.0, 3000.0, 5000), 1e-3   # more points than one batch (lti.BLOCK)
    assert w.size > lti.BLOCK
    z = lti.unit_circle(w, dt)
    assert_allclose(np.abs(z), 1.0, rtol=1e-15)
    sysd = control.ss(A, B, C, D, dt)
    ref = np.array([sysd(zk)[0] for zk in z[::97]])                  # (points, inputs)
    got = lti.response(A, B, C[0], D[0], z)
    assert got.shape == (w.size, 3)
    assert_allclose(got[::97], ref, rtol=1e-10, atol=1e-12)
    assert_allclose(lti.response(A, B[:, 1], C[0], D[0, 1], z), got[:, 1], rtol=1e-12)   # 1-D B: one input
    sysc = control.ss(A, B, C, D)
    assert_allclose(lti.response(A, B, C[0], D[0], 1j * w[:50]), np.array([sysc(1j * x)[0] for x in w[:50]]),
                    rtol=1e-10, atol=1e-12)


def test_modal_response_equals_the_solved_one_and_falls_back_when_defective(system):
    A, B, C, D = system
    z = lti.unit_circle(np.linspace(0.5, 3000.0, 400), 1e-3)
    assert_allclose(lti.modal_response(A, B, C[0], D[0], z), lti.response(A, B, C[0], D[0], z), rtol=1e-9,
                    atol=1e-12)
    jordan = np.array([[0.5, 1.0], [0.0, 0.5]])      # defective: one eigenvector, cond V = inf
    b, c = np.array([0.0, 1.0]), np.array([1.0, 0.0])
    expect = 1.0 / (z - 0.5) ** 2                     # c (zI - J)^-1 b of a 2x2 Jordan block
    assert_allclose(lti.modal_response(jordan, b, c, 0.0, z), expect, rtol=1e-12)


def test_no_states_is_the_feedthrough():
    z = lti.unit_circle([1.0, 2.0], 1e-3)
    out = lti.response(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros(0), np.array([0.5, -2.0]), z)
    assert_allclose(out, [[0.5, -2.0], [0.5, -2.0]])
    assert_allclose(lti.modal_response(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros(0), np.array([0.5, -2.0]), z),
                    out)
