"""The runtime: trajectories vs analytic/independent solutions, parameters, initialization,
results and CSV, methods, errors."""
from __future__ import annotations

import io
import math

import numpy as np
import pytest
import sympy
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, fsolve

from pshev_dsl.diagnostics import InitializationError, SimulationError, UsageError
from compiler.codegen import compile_causal
from compiler.runtime import simulate
from compiler.runtime import progress as progress_mod
from compiler.runtime.result import Result
from compiler.runtime.simulation import output_times
from compiler.structure.causal import Assign

from test_runtime_models import (
    D, S, build, chain, coupled_masses, delayed_sine, eq, implicit_pair, implicit_scalar,
    mass_matrix_entries, mass_spring, two_stiffness_oscillator, vanishing_root,
)


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PSHEV_CACHE", str(tmp_path / "cache"))


def run(model, **kw):
    kw.setdefault("progress", False)
    return simulate(compile_causal(model, use_cache=False, mode=kw.pop("mode", None)), **kw)


def damped_x(t, m=1.0, k=4.0, d=0.4, x0=1.0):
    w0 = math.sqrt(k / m)
    zeta = d / (2 * math.sqrt(k * m))
    wd = w0 * math.sqrt(1 - zeta ** 2)
    return np.exp(-zeta * w0 * t) * x0 * (np.cos(wd * t) + zeta * w0 / wd * np.sin(wd * t))


# trajectories ------------------------------------------------------------------------------
@pytest.mark.parametrize("method", [None, "RK45", "DOP853", "BDF", "Radau", "LSODA"])
def test_damped_mass_spring_matches_analytic(method):
    """Every method at tolerance 1e-6 stays within 1e-4 of the analytic solution over 10 s."""
    r = run(mass_spring(), method=method)
    assert r.time[0] == 0.0 and r.time[-1] == 10.0 and len(r.time) == 501
    np.testing.assert_allclose(r["x"], damped_x(r.time), atol=1e-4)
    np.testing.assert_allclose(r["F"], -4.0 * r["x"] - 0.4 * r["v"], atol=1e-12)
    np.testing.assert_allclose(r["minusF"], -r["F"], atol=0)
    np.testing.assert_allclose(r["der(v)"], r["F"], atol=1e-12)


def hand_coupled(n):
    k, d, kc, F, w = 4.0, 0.3, 1.5, 2.0, 3.0
    q = sympy.symbols(f"q0:{n}")
    M = sympy.lambdify([q], sympy.Matrix(mass_matrix_entries(q, n)), "numpy")

    def f(t, y):
        qv, vv = y[0::2], y[1::2]
        b = -k * qv - d * vv
        b[1:] += kc * (qv[:-1] - qv[1:])
        b[:-1] += kc * (qv[1:] - qv[:-1])
        b[0] += F * np.sin(w * t)
        a = np.linalg.solve(np.array(M(qv), dtype=float), b)
        out = np.empty_like(y)
        out[0::2], out[1::2] = vv, a
        return out

    y0 = np.zeros(2 * n)
    y0[0::2] = 0.2 * np.arange(1, n + 1)
    return f, y0


@pytest.mark.parametrize("n", [2, 4])
def test_linear_system_model_matches_independent_scipy(n):
    """Symbolic (n=2) and numeric (n=4) linear blocks vs numpy.linalg.solve in a hand rhs."""
    r = run(coupled_masses(n), method="DOP853", tolerance=1e-9)
    f, y0 = hand_coupled(n)
    ref = solve_ivp(f, (0, 3), y0, method="DOP853", rtol=1e-11, atol=1e-11, t_eval=r.time)
    acc = np.array([f(t, y)[1::2] for t, y in zip(ref.t, ref.y.T)])
    for i in range(n):
        np.testing.assert_allclose(r[f"q{i}"], ref.y[2 * i], atol=1e-6)
        np.testing.assert_allclose(r[f"a{i}"], acc[:, i], atol=1e-5)


def test_scalar_newton_block_matches_independent_scipy():
    r = run(implicit_scalar(), method="RK45", tolerance=1e-8)
    y_of = lambda x: brentq(lambda y: y ** 3 + y - x, -10.0, 10.0, xtol=1e-15)
    ref = solve_ivp(lambda t, x: [-y_of(x[0]) + math.cos(t)], (0, 4), [2.0], rtol=1e-10,
                    atol=1e-12, t_eval=r.time)
    np.testing.assert_allclose(r["x"], ref.y[0], atol=1e-6)
    np.testing.assert_allclose(r["y"] ** 3 + r["y"], r["x"], atol=1e-9)


def test_pair_newton_block_with_torn_variable_matches_independent_scipy():
    r = run(implicit_pair(), method="RK45", tolerance=1e-8)

    def alg(x):
        def res(y):
            w = y[0] + math.sin(y[1]) / 2
            return [y[0] ** 3 + w - x[0], y[1] + 0.2 * w * w - x[1]]
        y = fsolve(res, [0.0, 0.0], xtol=1e-11)
        return y, y[0] + math.sin(y[1]) / 2

    def f(t, x):
        y, w = alg(x)
        return [-y[0] + math.sin(t), -y[1] + w / 10]

    ref = solve_ivp(f, (0, 4), [1.0, -0.5], rtol=1e-10, atol=1e-12, t_eval=r.time)
    np.testing.assert_allclose(r["x1"], ref.y[0], atol=1e-6)
    np.testing.assert_allclose(r["x2"], ref.y[1], atol=1e-6)
    np.testing.assert_allclose(r["w"], r["y1"] + np.sin(r["y2"]) / 2, atol=1e-12)


def test_newton_failure_names_the_block_and_the_time():
    with pytest.raises(SimulationError) as err:
        run(vanishing_root(), method="RK45")
    text = err.value.render()
    assert "root block (y)" in text and "y^2 = x" in text
    t = float(text.split("at time ")[1].split()[0])
    assert 1.0 <= t < 1.2


@pytest.mark.parametrize("method", ["BDF", "Radau", "LSODA"])
def test_stiff_methods_with_jacobian_agree_with_rk45(method):
    ref = run(chain(12), method="RK45", tolerance=1e-8)
    r = run(chain(12), method=method, tolerance=1e-8)
    for name in ("inertia1.phi", "inertia12.w", "spring6.tau"):
        np.testing.assert_allclose(r[name], ref[name], atol=2e-4 * np.ptp(ref[name]))


def test_stiff_method_evaluates_the_generated_jacobian():
    r = run(implicit_pair(), method="BDF")
    assert r.stats.jac_calls >= 1 and r.stats.lu_decompositions >= 1
    ref = run(implicit_pair(), method="RK45", tolerance=1e-9)
    np.testing.assert_allclose(r["x1"], ref["x1"], atol=1e-4)


def test_chain_in_vector_mode_matches_analytic_two_inertia_motion():
    """Two inertias, torque tau0 on the first: r = phi2 - phi1 = -tau0/(2c) (1 - cos wt)."""
    J, c, tau0 = 2.0, 50.0, 1.0
    r = run(chain(2, J=J, c=c, tau=tau0, stop=2.0), mode="vector", method="DOP853",
            tolerance=1e-10)
    w = math.sqrt(2 * c / J)
    rel = -tau0 / (2 * c) * (1 - np.cos(w * r.time))
    np.testing.assert_allclose(r["spring1.phi_rel"], rel, atol=1e-8)
    cm = (r["inertia1.phi"] + r["inertia2.phi"]) / 2
    np.testing.assert_allclose(cm, tau0 * r.time ** 2 / (4 * J), atol=1e-8)


# relations and events ----------------------------------------------------------------------
@pytest.mark.parametrize("method", ["RK45", "LSODA"])
def test_time_event_is_hit_exactly(method):
    """x = 0 until T = 0.3, then A (1 - cos(w (t - T)))/w: one time event, no search."""
    r = run(delayed_sine(), method=method, tolerance=1e-9)
    w = 2 * math.pi * 1.5
    want = np.where(r.time < 0.3, 0.0, 2.0 * (1 - np.cos(w * (r.time - 0.3))) / w)
    np.testing.assert_allclose(r["x"], want, atol=1e-7)
    assert (r.stats.time_events, r.stats.state_events) == (1, 0)


def test_relation_value_at_the_start_follows_the_start_time():
    r = run(delayed_sine(T=0.0), method="RK45", tolerance=1e-9)  # time < 0 is false at 0
    w = 2 * math.pi * 1.5
    np.testing.assert_allclose(r["x"], 2.0 * (1 - np.cos(w * r.time)) / w, atol=1e-7)
    assert r.stats.time_events == 0


def two_stiffness_exact(t, k1=4.0, k2=25.0):
    """Half-periods pi/w1 (x > 0) and pi/w2 (x < 0), starting at x = 1, v = 0."""
    w1, w2 = math.sqrt(k1), math.sqrt(k2)
    period = math.pi / w1 + math.pi / w2
    out = []
    for s in np.asarray(t) % period:
        if s <= math.pi / (2 * w1):
            out.append(math.cos(w1 * s))
        elif s <= math.pi / (2 * w1) + math.pi / w2:
            out.append(-w1 / w2 * math.sin(w2 * (s - math.pi / (2 * w1))))
        else:
            out.append(math.sin(w1 * (s - math.pi / (2 * w1) - math.pi / w2)))
    return np.array(out)


@pytest.mark.parametrize("method", ["DOP853", "Radau"])
def test_state_events_switch_the_frozen_relation_at_each_zero(method):
    r = run(two_stiffness_oscillator(), method=method, tolerance=1e-10)
    np.testing.assert_allclose(r["x"], two_stiffness_exact(r.time), atol=1e-6)
    w1, w2 = 2.0, 5.0
    zeros = [math.pi / (2 * w1)]
    while zeros[-1] < 4.0:
        zeros.append(zeros[-1] + (math.pi / w2 if len(zeros) % 2 else math.pi / w1))
    assert r.stats.state_events == len(zeros) - 1
    np.testing.assert_array_equal(r["k"], np.where(r["x"] > 1e-9, 4.0,
                                                   np.where(r["x"] < -1e-9, 25.0, r["k"])))


def test_relation_loop_that_never_settles_is_reported():
    y, rel = S("y"), S("$rel1")
    m = build("Flip", ["x"], [Assign(y, sympy.Piecewise((1, rel), (-1, True))),
                              Assign(D("x"), y)],
              algebraics=["y"], initial=[eq(S("x"), "x = 0")], relations=[("$rel1", y < 0)])
    with pytest.raises(SimulationError, match=r"\$rel1"):
        run(m)


# parameters --------------------------------------------------------------------------------
def test_parameter_override_changes_the_trajectory():
    r = run(mass_spring(), params={"k": 9.0, "x0": 0.5}, method="DOP853")
    np.testing.assert_allclose(r["x"], damped_x(r.time, k=9.0, x0=0.5), atol=1e-5)
    assert r.parameters["k"] == 9.0


def test_dependent_parameters_follow_an_override():
    """inertia{i}.J are bound to J: overriding J changes both inertias (analytic check)."""
    r = run(chain(2, c=50.0, stop=2.0), params={"J": 2.0}, method="DOP853", tolerance=1e-10)
    assert r.parameters["inertia1.J"] == r.parameters["inertia2.J"] == 2.0
    w = math.sqrt(2 * 50.0 / 2.0)
    np.testing.assert_allclose(r["spring1.phi_rel"], -1 / 100 * (1 - np.cos(w * r.time)),
                               atol=1e-8)


def test_unknown_parameter_is_a_usage_error_with_a_hint():
    with pytest.raises(UsageError, match="no parameter 'kk'.*'k'"):
        run(mass_spring(), params={"kk": 1.0})
    with pytest.raises(UsageError, match="needs a number"):
        run(mass_spring(), params={"k": "stiff"})


# initialization ----------------------------------------------------------------------------
def forced_oscillator(initial):
    """m x'' = -k x - d v + F0 + sin(t), m = 1, k = 4, d = 0.4, F0 = 2."""
    x, v = S("x"), S("v")
    blocks = [Assign(D("x"), v),
              Assign(D("v"), -4 * x - sympy.Rational(2, 5) * v + S("F0") + sympy.sin(S("time")))]
    return build("Forced", ["x", "v"], blocks, params=[("F0", 2.0)], initial=initial,
                 starts={"x": 0.0, "v": 0.0})


def test_steady_state_initial_equation_gives_the_analytic_start():
    """der(v) = 0 and v = 0 at t = 0: x(0) = F0/k = 0.5; then vs an independent solution."""
    model = forced_oscillator([eq(D("v"), "der(v) = 0"), eq(S("v"), "v = 0")])
    r = run(model, stop=5.0, method="DOP853", tolerance=1e-9)
    assert r["x"][0] == pytest.approx(0.5, abs=1e-12)
    assert r.stats.init_iterations >= 1
    ref = solve_ivp(lambda t, y: [y[1], -4 * y[0] - 0.4 * y[1] + 2 + math.sin(t)], (0, 5),
                    [0.5, 0.0], method="DOP853", rtol=1e-11, atol=1e-12, t_eval=r.time)
    np.testing.assert_allclose(r["x"], ref.y[0], atol=1e-7)


def relative_chain(n=12):
    """States are relative angles r_i; absolute angles phi_i = r_1 + ... + r_i are computed
    (as the structure pass does when it selects relative states); phi_i = i/10 is fixed."""
    blocks, initial, states = [], [], []
    for i in range(1, n + 1):
        r, phi = S(f"r{i}"), S(f"phi{i}")
        blocks.append(Assign(phi, r + S(f"phi{i - 1}") if i > 1 else r))
        blocks.append(Assign(D(f"r{i}"), -r))
        initial.append(eq(phi - sympy.Rational(i, 10), f"phi{i} = {i / 10}"))
        states.append(f"r{i}")
    return build(f"Relative{n}", states, blocks, algebraics=[f"phi{i}" for i in range(1, n + 1)],
                 initial=initial)


@pytest.mark.parametrize("mode", ["scalar", "vector"])
def test_initial_equations_on_computed_variables_are_solved_block_by_block(mode):
    """Block-triangular initial system (each phi_i adds one state): r_i(0) = 0.1, then decay."""
    r = run(relative_chain(), mode=mode, stop=1.0, method="DOP853", tolerance=1e-10)
    for i in range(1, 13):
        np.testing.assert_allclose(r[f"r{i}"], 0.1 * np.exp(-r.time), atol=1e-9)
        assert r[f"phi{i}"][0] == pytest.approx(i / 10, abs=1e-12)


def test_nonlinear_initial_equation_is_solved_by_newton():
    x = S("x")
    model = build("Root2", ["x"], [Assign(D("x"), x ** 2 - 2)],
                  initial=[eq(D("x"), "der(x) = 0")], starts={"x": 1.0})
    r = run(model, stop=0.1)
    assert r["x"][0] == pytest.approx(math.sqrt(2), abs=1e-12)
    assert np.ptp(r["x"]) < 1e-8  # an equilibrium stays put


def test_under_specified_initialization_names_the_free_state():
    model = forced_oscillator([eq(S("x") - 1, "x = 1")])
    with pytest.raises(InitializationError, match="under-specified.* of v$"):
        run(model, strict_init=True)  # by default v = start (tests/test_init_tools.py)


def test_over_specified_initialization_names_the_extra_equation():
    model = forced_oscillator([eq(S("x") - 1, "x = 1"), eq(S("v"), "v = 0"),
                               eq(D("x"), "der(x) = 0")])
    with pytest.raises(InitializationError, match="over-specified.*'der\\(x\\) = 0'"):
        run(model, strict_init=True)  # by default checked numerically


def test_a_state_fixed_twice_is_reported_with_both_equations():
    model = forced_oscillator([eq(S("x") - 1, "x = 1"), eq(S("x") - 2, "x = 2"),
                               eq(S("v"), "v = 0")])
    with pytest.raises(InitializationError, match="'x = 1' and 'x = 2'.* of x"):
        run(model, strict_init=True)
    with pytest.raises(InitializationError, match="inconsistent: 'x = 2' does not hold"):
        run(model)


def test_initial_residual_without_root_names_the_equation():
    x = S("x")
    model = build("NoRoot", ["x"], [Assign(D("x"), -x)], starts={"x": 1.0},
                  initial=[eq(x ** 2 + 1, "x^2 + 1 = 0")])
    with pytest.raises(InitializationError, match="x\\^2 \\+ 1 = 0"):
        run(model)


# results -----------------------------------------------------------------------------------
def test_csv_header_quotes_names_and_patterns_select(tmp_path):
    r = run(mass_spring(stop=1.0), interval=0.25)
    path = tmp_path / "out.csv"
    r.to_csv(path)
    lines = path.read_text().splitlines()
    assert lines[0] == '"time","x","der(x)","v","der(v)","F","a","minusF"'
    assert len(lines) == 1 + 5
    first = [float(v) for v in lines[1].split(",")]
    assert first[:4] == [0.0, 1.0, 0.0, 0.0]
    r.to_csv(path, patterns=["der(*)", "x"])
    lines = path.read_text().splitlines()
    assert lines[0] == '"time","x","der(x)","der(v)"'
    last = [float(v) for v in lines[-1].split(",")]
    assert last[0] == 1.0 and last[1] == r["x"][-1]  # repr round-trips exactly
    with pytest.raises(UsageError, match="no variable matches 'y\\*'"):
        r.to_csv(path, patterns=["y*"])


@pytest.mark.parametrize("formatter", ["orjson", "repr"])
def test_csv_numbers_round_trip_exactly_in_chunks(tmp_path, monkeypatch, formatter):
    """Every value, over 600 decades, subnormals, -0.0 and (through repr) NaN and inf, reads
    back as the same double; rows split across chunks stay whole; aliases share columns."""
    from compiler.runtime import result as result_module
    if formatter == "repr":
        monkeypatch.setattr(result_module, "_orjson", None)
    else:
        pytest.importorskip("orjson")
    monkeypatch.setattr(result_module, "CSV_CHUNK", 7)  # 2 rows of 3 values at a time
    rng = np.random.default_rng(5)
    n = 301
    time = np.sort(rng.uniform(0.0, 10.0, n))
    values = rng.standard_normal((n, 2)) * 10.0 ** rng.uniform(-300, 300, (n, 2))
    values[:3, 0] = [5e-324, -0.0, 1e-5]
    res = Result(time, ["a", "b", "c"], values, columns=[0, 1, 0])
    path = tmp_path / "r.csv"
    res.to_csv(path)
    lines = path.read_text().splitlines()
    assert lines[0] == '"time","a","b","c"' and len(lines) == n + 1
    back = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert np.array_equal(back, np.column_stack([time, values, values[:, 0]]))
    assert str(back[1, 1]) == "-0.0"
    values[5, 1], values[6, 0] = np.nan, -np.inf  # orjson cannot write these: repr does
    buf = io.StringIO()
    Result(time, ["a", "b"], values).to_csv(buf)
    rows = buf.getvalue().splitlines()
    assert rows[6].split(",")[2] == "nan" and rows[7].split(",")[1] == "-inf"
    assert float(rows[8].split(",")[1]) == values[7, 0]


def test_result_access_and_stats():
    r = run(mass_spring(stop=2.0), method="RK45")
    assert r.names[0] == "x" and "F" in r and "nope" not in r
    assert r["time"] is r.time
    # aliases share one stored column: a = der(v), der(x) = v
    assert r.values.shape[1] == len(r.names) - 2
    assert np.shares_memory(r["a"], r["der(v)"]) and np.array_equal(r["der(x)"], r["v"])
    with pytest.raises(KeyError):
        r["nope"]
    s = r.stats
    assert s.method == "RK45" and s.steps > 5 and s.rhs_calls >= 6 * s.steps
    assert s.output_points == 501
    assert set(s.wall) >= {"parameters", "initialization", "integration", "output", "total"}


def test_failing_output_expression_is_reported_with_its_time():
    """y = sqrt(x) is only recorded, never integrated: x < 0 after t = 1 must be an error
    (numpy over many points gives nan there; the runtime re-evaluates such rows one by one)."""
    x = S("x")
    m = build("Sqrt", ["x"], [Assign(D("x"), sympy.Integer(-1)), Assign(S("y"), sympy.sqrt(x))],
              algebraics=["y"], initial=[eq(x - 1, "x = 1")])
    with pytest.raises(SimulationError, match="outputs failed at time 1.1: math domain error"):
        run(m, stop=2.0, interval=0.1, method="RK45")


def test_output_points_end_exactly_at_stop():
    t = output_times(0.0, 1.0, 0.3)
    np.testing.assert_allclose(t, [0.0, 0.3, 0.6, 0.9, 1.0])
    assert output_times(0.0, 1.0, 0.25)[-1] == 1.0 and len(output_times(0.0, 1.0, 0.25)) == 5


def test_experiment_defaults_and_bad_options():
    r = run(mass_spring(stop=3.0))
    assert r.time[-1] == 3.0 and r.time[1] == pytest.approx(3.0 / 500)
    with pytest.raises(UsageError, match="unknown integration method 'Euler'"):
        run(mass_spring(), method="Euler")
    with pytest.raises(UsageError, match="stop time"):
        run(mass_spring(), start=2.0, stop=1.0)
    with pytest.raises(UsageError, match="tolerance"):
        run(mass_spring(), tolerance=0)


def test_model_without_states_is_evaluated_at_each_output_point():
    model = build("Algebraic", [], [Assign(S("y"), sympy.sin(S("time")) * S("A"))],
                  params=[("A", 3.0)], algebraics=["y"])
    r = run(model, stop=2.0, interval=0.5)
    np.testing.assert_allclose(r["y"], 3.0 * np.sin(r.time), atol=1e-15)


def test_progress_bar_only_when_asked_or_on_a_terminal(capsys, monkeypatch):
    monkeypatch.setattr(progress_mod, "DELAY", 0.0)
    run(mass_spring(stop=1.0), progress=True)
    assert "simulate" in capsys.readouterr().err
    run(mass_spring(stop=1.0), progress=None)  # pytest's stderr is not a terminal
    run(mass_spring(stop=1.0), progress=False)
    assert capsys.readouterr().err == ""
