"""Method CVODE (SUNDIALS CVODE driven in C, compiler/runtime/cvode.py) and method auto's
switch to it: a stiff model with state events and reinit against the analytic crossing
times, the same model with LSODA, and scikit-sundae's own CVODE on Robertson."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import model_path
from pshev_dsl import api
from pshev_dsl.diagnostics import UsageError

pytest.importorskip("sksundae")
from compiler.runtime import cbackend, cvode  # noqa: E402

pytestmark = pytest.mark.skipif(cbackend.compiler() is None, reason="no C compiler")

L = 1e4  # StiffCrossings' rate: x follows cos(time) with the lag 1/L


@pytest.fixture(scope="module")
def crossings():
    return api.load(model_path("numbers.pshev"), model="Numbers.StiffCrossings")


def exact_crossing(k: int) -> float:
    """x(t) = (L^2 cos t + L sin t)/(L^2 + 1) + C exp(-L t) crosses 0 where tan t = -L (C
    is ~1e-8, gone after 1 ms)."""
    return k * np.pi - np.arctan(L)


@pytest.mark.parametrize("method", [None, "CVODE"])
def test_state_events_of_a_stiff_model_are_located(method, crossings):
    res = crossings.simulate(method=method, progress=False)
    assert res.stats.method == "CVODE"
    if method is None:
        assert any("switched to CVODE" in n for n in res.stats.notes), res.stats.notes
    assert res["down"][-1] == 2 and res["up"][-1] == 1
    assert res.stats.state_events == 3
    # the crossing search runs on CVODE's interpolant: its error is the state's (~1e-7
    # here) over |dx/dt| = 1
    assert abs(res["t_down"][-1] - exact_crossing(3)) < 1e-6
    assert abs(res["t_up"][-1] - exact_crossing(2)) < 1e-6
    # reinit(y, 0) at each downward crossing: y is the time since the last one
    t, y, t_down = res.time, res["y"], res["t_down"]
    after = t_down > 0
    np.testing.assert_allclose(y[after], (t - t_down)[after], atol=1e-9)
    np.testing.assert_allclose(y[~after], t[~after], atol=1e-9)
    # x against the analytic solution away from the start transient
    xp = (L * L * np.cos(t) + L * np.sin(t)) / (L * L + 1)
    assert np.max(np.abs(res["x"][t > 0.01] - xp[t > 0.01])) < 1e-5


def test_cvode_through_sample_clocks():
    """Time events restart CVODE (the set point changes): x after the k-th sample at t_k is
    k + (x(t_k) - k) exp(-L (t - t_k)), x(t_k) the previous lag's value at t_k."""
    m = api.load(model_path("numbers.pshev"), model="Numbers.StiffSampled")
    res = m.simulate(method="CVODE", progress=False)
    assert res.stats.method == "CVODE" and res.stats.time_events == 10
    lam, t = 1e3, res.time
    exact, x_k, u = np.zeros_like(t), 0.0, 0.0
    for k in range(11):
        t_k = 0.05 + 0.1 * (k - 1) if k else 0.0
        t_next = 0.05 + 0.1 * k
        inside = (t >= t_k) & (t < t_next) if k < 10 else t >= t_k
        exact[inside] = u + (x_k - u) * np.exp(-lam * (t[inside] - t_k))
        x_k = u + (x_k - u) * np.exp(-lam * (t_next - t_k))
        u += 1
    np.testing.assert_allclose(res["x"], exact, atol=2e-5)
    # an output point at a sample shows the value after it (0.15 is before 0.05 + 0.1, a
    # rounding error later)
    samples = 0.05 + 0.1 * np.arange(10)
    np.testing.assert_array_equal(res["u"], (t[:, None] >= samples).sum(axis=1))


def test_cvode_agrees_with_lsoda_on_the_stiff_model(crossings):
    a = crossings.simulate(method="CVODE", progress=False)
    b = crossings.simulate(method="LSODA", progress=False)
    for name in ("x", "y", "t_down", "t_up"):
        assert np.max(np.abs(a[name] - b[name])) < 2e-5, name


def test_robertson_is_as_accurate_as_scikit_sundae_cvode():
    """The same CVODE called directly (scikit-sundae, Python rhs) at the tolerance the driver
    asks for: against the tight Radau reference, the driver's error is within 1.5x the
    direct call's (their step sequences differ a little: 1.87e-6 and 1.90e-6 in y1), and
    within the 10x of tests/test_numbers_stiff.py at the run's tolerance."""
    from sksundae.cvode import CVODE
    from scipy.integrate import solve_ivp

    from test_numbers_stiff import robertson

    m = api.load(model_path("numbers.pshev"), model="Numbers.Robertson")
    res = m.simulate(method="CVODE", tolerance=1e-6, progress=False)
    ref = solve_ivp(robertson, (0, 40), [1, 0, 0], method="Radau", rtol=1e-12,
                    atol=[1e-14, 1e-18, 1e-14], t_eval=res.time)

    def rhs(t, y, yp):
        yp[:] = robertson(t, y)

    tol = 1e-6 * cvode.TOLERANCE_FACTOR
    direct = CVODE(rhs, method="BDF", rtol=tol, atol=tol).solve(res.time, [1.0, 0.0, 0.0])
    assert direct.success
    for i, name in ((0, "y1"), (2, "y3")):
        ours = np.max(np.abs(res[name] - ref.y[i]))
        theirs = np.max(np.abs(direct.y[:, i] - ref.y[i]))
        assert ours < 1.5 * theirs and ours < 1e-5, (name, ours, theirs)
    # y2 (below 4e-5) lies under the absolute tolerance: both are within it (8e-9, 1e-9)
    assert np.max(np.abs(res["y2"] - ref.y[1])) < tol
    assert np.max(np.abs(direct.y[:, 1] - ref.y[1])) < tol


def test_method_cvode_without_a_c_library_is_refused(monkeypatch):
    m = api.load(model_path("numbers.pshev"), model="Numbers.Robertson")
    monkeypatch.setattr(cvode, "sundials_libraries", lambda: None)
    with pytest.raises(UsageError, match="scikit-sundae"):
        m.simulate(method="CVODE", progress=False)
    res = m.simulate(progress=False)  # auto: LSODA, saying why not CVODE
    assert res.stats.method == "LSODA"
    assert any("not CVODE: scikit-sundae" in n for n in res.stats.notes), res.stats.notes


def test_a_derivative_that_is_not_finite_is_reported_as_dopri5_reports_it(tmp_path):
    """sqrt(1 - time) past t = 1: CVODE's steps shrink to nothing at 1; the error is
    DOPRI5's (not a hang, not SUNDIALS' warnings)."""
    from pshev_dsl.diagnostics import SimulationError

    path = tmp_path / "nan.pshev"
    path.write_text("model NanM\n  Real x(start = 0, fixed = true);\nequation\n"
                    "  der(x) = sqrt(1 - time);\nannotation(experiment(StopTime = 2));\n"
                    "end NanM;\n")
    m = api.load(str(path))
    messages = []
    for method in ("CVODE", "DOPRI5"):
        with pytest.raises(SimulationError) as e:
            m.simulate(method=method, progress=False)
        messages.append(str(e.value))
    assert messages[0] == messages[1] and "not finite" in messages[0], messages


def test_cvode_starts_with_steps_far_below_a_femtosecond(tmp_path):
    """tau*der(x) = 1 - x with tau = 1e-12 s: CVODE's first steps at t = 0 are ~1e-22 s and
    grow. The stall check is relative to |t| only (a step below 1e-14 s absolute was taken
    for a stall: Electrical.Analog.Examples.Rectifier stopped at 6e-15 s); the result meets
    the closed form 1 - exp(-t/tau)."""
    path = tmp_path / "fast.pshev"
    path.write_text("model FastStart\n  parameter Real tau = 1e-12;\n"
                    "  Real x(start = 0, fixed = true);\nequation\n  tau*der(x) = 1 - x;\n"
                    "end FastStart;\n")
    res = api.load(str(path)).simulate(method="CVODE", stop=1e-10, interval=1e-12,
                                       tolerance=1e-8, progress=False)
    t = np.asarray(res["time"])
    assert res.stats.method == "CVODE" and len(t) == 101
    assert np.max(np.abs(np.asarray(res["x"]) - (1 - np.exp(-t / 1e-12)))) < 1e-7
