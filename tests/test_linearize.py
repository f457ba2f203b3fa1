"""`pshev linearize`: the two-inertia spring against its analytic matrices and eigenvalues; a
steady state; the PS-PHEV plant's A (the generated symbolic Jacobian) against central
differences of its generated right-hand side."""
from __future__ import annotations

import json

import numpy as np
import pytest

from helpers import model_path
from pshev_dsl import api
from pshev_dsl.cli import main

TWO = model_path("two_inertia.pshev")
J1, J2, C, D = 0.5, 2.0, 100.0, 1.0


def _json(capsys, *args) -> dict:
    assert main(["linearize", TWO, "--json", *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_two_inertia_matrices_and_eigenvalues(capsys):
    lin = _json(capsys)
    assert lin["states"] == ["phi1", "w1", "phi2", "w2"]
    assert lin["inputs"] == ["tau"] and lin["outputs"] == ["w_load", "a_drive"]
    k, b = C / J1, D / J1
    A = [[0, 1, 0, 0], [-k, -b, k, b], [0, 0, 0, 1], [C / J2, D / J2, -C / J2, -D / J2]]
    np.testing.assert_allclose(lin["A"], A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lin["B"], [[0], [1 / J1], [0], [0]], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(lin["C"], [[0, 0, 0, 1], A[1]], rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(lin["D"], [[0], [1 / J1]], rtol=1e-8, atol=1e-10)
    # s^2 (s^2 + d (1/J1 + 1/J2) s + c (1/J1 + 1/J2)): a rigid-body pair and the resonance
    m = 1 / J1 + 1 / J2
    re, im = -D * m / 2, np.sqrt(C * m - (D * m / 2) ** 2)
    poles = np.sort_complex([complex(*p) for p in lin["poles"]])
    expected = np.sort_complex([complex(re, -im), complex(re, im), 0, 0])
    np.testing.assert_allclose(poles, expected, atol=1e-9)


def test_chosen_inputs_outputs_and_steady_state(capsys):
    lin = _json(capsys, "--steady", "--param", "c0=50", "--outputs", "phi1,phi2,tau")
    tau, c0 = 2.0, 50.0
    np.testing.assert_allclose(lin["x"], [tau / c0 + tau / C, 0, tau / c0, 0], atol=1e-12)
    np.testing.assert_allclose(lin["C"], [[1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0]], atol=1e-9)
    np.testing.assert_allclose(lin["D"], [[0], [0], [1]], atol=1e-9)
    # with the housing spring all four poles are the two damped modes of a 2-dof system
    M, K = np.diag([J1, J2]), np.array([[C, -C], [-C, C + c0]])
    Dm = np.array([[D, -D], [-D, D]])
    Aref = np.block([[np.zeros((2, 2)), np.eye(2)],
                     [-np.linalg.solve(M, K), -np.linalg.solve(M, Dm)]])
    ref = np.sort_complex(np.linalg.eigvals(Aref))
    np.testing.assert_allclose(np.sort_complex([complex(*p) for p in lin["poles"]]), ref,
                               rtol=1e-10)


def test_linearize_user_errors(capsys):
    for args, fragment in ((["--inputs", "nope"], "no input 'nope'"),
                           (["--inputs", "J1"], "is a parameter, not an input"),
                           (["--outputs", "nope"], "no variable 'nope'"),
                           (["--steady"], "no steady state"),  # tau accelerates the chain
                           (["--at", "-1"], "before the start time")):
        assert main(["linearize", TWO, *args]) == 2
        err = capsys.readouterr().err
        assert "pshev: error:" in err and fragment in err and "Traceback" not in err


def test_text_mat_and_bode_outputs(tmp_path, capsys):
    import scipy.io
    out, bode = tmp_path / "lin.mat", tmp_path / "bode.png"
    assert main(["linearize", TWO, "--out", str(out), "--bode", str(bode)]) == 0
    text = capsys.readouterr().out
    assert "A (4 x 4):" in text and "poles:" in text
    mat = scipy.io.loadmat(out)
    np.testing.assert_allclose(mat["B"], [[0], [2], [0], [0]], atol=1e-8)
    assert bode.stat().st_size > 10_000


def test_plant_jacobian_matches_central_differences():
    """PS-PHEV plant in ECVT (engine firing, examples/plant_mt.pshev at 2.6 s): every entry
    of A within 1e-6 relative of a Richardson-extrapolated central difference of the rhs."""
    from compiler.linearize import OperatingPoint
    compiled = api.load(str(model_path("../../examples/plant_mt.pshev"))).compiled()
    point = OperatingPoint(compiled, 2.6, None, None)
    A = point.jacobian()

    def central(h):
        cols = []
        for j in range(len(point.x)):
            step = h * max(1.0, abs(point.x[j]))
            e = np.zeros_like(point.x)
            e[j] = step
            cols.append((point.rhs(point.x + e) - point.rhs(point.x - e)) / (2 * step))
        return np.column_stack(cols)

    fd = (4 * central(5e-6) - central(1e-5)) / 3
    row = np.abs(A).max(axis=1, keepdims=True)
    assert A.shape == (13, 13) and np.count_nonzero(A) > 30
    assert np.all(np.abs(A - fd) <= 1e-6 * np.maximum(np.abs(A), 1e-3 * row))


def test_api_linearize_defaults_to_the_interface():
    m = api.load(TWO)
    assert m.interface() == (("tau",), ("w_load", "a_drive"))
    lin = m.linearize(outputs=["w_load"])
    assert lin.as_dict()["u"] == [2.0] and lin.D.shape == (1, 1)
    assert "<Model TwoInertia" in repr(m) and "<table>" in m._repr_html_()


def test_index_reduced_pendulum_at_a_time_and_at_rest(capsys):
    """The Cartesian pendulum (index 3; states x, vx): at t = 0.7 s A and C equal the
    derivatives of the closed form der(vx) = -x (vx^2 + vy^2 - g y) / L^2 with
    y = -sqrt(L^2 - x^2), vy = -x vx / y; at rest (--steady) the poles are +-j sqrt(g/L)."""
    import sympy
    L, g = 1.2, 9.81
    path = model_path("pendulum.pshev")
    assert main(["linearize", path, "--at", "0.7", "--json", "--outputs", "y,vy"]) == 0
    lin = json.loads(capsys.readouterr().out)
    x, vx = sympy.symbols("x vx")
    y = -sympy.sqrt(L**2 - x**2)
    vy = -x * vx / y
    a = -x * (vx**2 + vy**2 - g * y) / L**2
    at = {x: lin["x"][0], vx: lin["x"][1]}
    assert abs(lin["x"][0]) > 0.1 and abs(lin["x"][1]) > 0.5  # a point away from rest
    grad = lambda e: [float(sympy.diff(e, s).subs(at)) for s in (x, vx)]  # noqa: E731
    np.testing.assert_allclose(lin["A"], [[0, 1], grad(a)], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(lin["C"], [grad(y), grad(vy)], rtol=1e-8, atol=1e-10)
    assert main(["linearize", path, "--steady", "--json"]) == 0
    rest = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(rest["x"], [0, 0], atol=1e-12)
    np.testing.assert_allclose(sorted(p[1] for p in rest["poles"]),
                               [-np.sqrt(g / L), np.sqrt(g / L)], rtol=1e-12)
