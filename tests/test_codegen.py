"""Code generation: printed expressions, rhs in both modes, Jacobians, parameters, the cache."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy

from pshev_dsl.diagnostics import NameLookupError, StructureError
from compiler.codegen import compile_causal, load_cached
from compiler.codegen import cache as cache_mod
from compiler.codegen.printer import Printer
from compiler.structure.causal import Assign, LinearSystem

from test_runtime_models import (
    D, S, absolute_chain, build, chain, coupled_masses, implicit_pair, implicit_scalar,
    mass_spring,
)

ROOT = Path(__file__).resolve().parents[1]
MODELS = {
    "mass_spring": mass_spring,
    "chain5": lambda: chain(5),
    "coupled2": lambda: coupled_masses(2),
    "coupled4": lambda: coupled_masses(4),
    "implicit_scalar": implicit_scalar,
    "implicit_pair": implicit_pair,
    "absolute_chain": absolute_chain,
}


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PSHEV_CACHE", str(tmp_path / "cache"))


def compiled(name, mode=None):
    return compile_causal(MODELS[name](), use_cache=False, mode=mode)


def functions(c, params=None):
    return c.bind(c.parameters(params) + list(c.discrete_starts))


def sample_state(c, seed=1):
    return np.random.default_rng(seed).uniform(-0.8, 0.8, c.n_states)


# printer -----------------------------------------------------------------------------------
@pytest.mark.parametrize("text", [
    "x - y", "-x*y/z", "x**2 - 3*y**3", "1/(x*y)", "x**-2", "sqrt(x**2 + 1)", "1/sqrt(z)",
    "exp(-x)*sin(y) + cos(z)", "atan2(y, x) + tanh(z)", "Abs(x) - sign(y)",
    "Min(x, y) + Max(x, z, 0.5)", "Piecewise((x, x > y), (y**2, True))", "log(z)/log(10)",
    "Mod(x, 0.3)", "floor(5*x) + ceiling(y)", "x**0.7 + 2**z", "-(x + y)**3", "x/2 - y/3",
])
def test_printed_code_evaluates_like_sympy(text):
    expr = sympy.sympify(text)
    x, y, z = sympy.symbols("x y z")
    code = Printer({"x": "x", "y": "y", "z": "z"})(expr)
    ns = {}
    exec("from math import *\nfrom compiler.runtime.support import sign as _sign\n"
         "from math import pow as _pow", ns)
    for vals in [(0.3, -0.7, 1.9), (1.4, 0.2, 0.6)]:
        want = float(expr.subs(dict(zip((x, y, z), vals))).evalf(30))
        got = eval(code, ns, dict(zip("xyz", vals)))
        assert got == pytest.approx(want, rel=1e-13, abs=1e-14), code


VECTOR_SAFE = ["x - y", "-x*y/z", "x**2 - 3*y**3", "1/(x*y)", "sqrt(x**2 + 1)", "1/sqrt(z)",
               "exp(-x)*sin(y) + cos(z)", "atan2(y, x) + tanh(z)", "Abs(x) - sign(y)",
               "Min(x, y) + Max(x, z, 0.5)", "Piecewise((x, x > y), (y**2, True))",
               "log(z)/log(10)", "Mod(x, 0.3)", "floor(5*x) + ceiling(y)", "x/2 - y/3"]


@pytest.mark.parametrize("text", VECTOR_SAFE)
def test_numpy_printed_code_evaluates_like_sympy_elementwise(text):
    expr = sympy.sympify(text)
    x, y, z = sympy.symbols("x y z")
    code = Printer({"x": "x", "y": "y", "z": "z"}, vector=True)(expr)
    pts = np.array([(0.3, -0.7, 1.9), (1.4, 0.2, 0.6), (-0.5, 0.9, 2.5)])
    got = eval(code, {"np": np}, {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2]})
    want = [float(expr.subs(dict(zip((x, y, z), p))).evalf(30)) for p in pts]
    np.testing.assert_allclose(np.broadcast_to(got, (3,)), want, rtol=1e-13, atol=1e-14)


def test_recurrence_becomes_a_cumulative_sum_in_vector_mode():
    src = compiled("absolute_chain", "vector").source
    rhs = src[src.index("def rhs"):src.index("def outputs")]
    assert rhs.count("_cumsum(") == 1 and "phi" not in rhs.replace("# phi", "")


def test_unknown_function_is_a_clear_error():
    m = build("Odd", ["x"], [Assign(D("x"), sympy.Function("frobnicate")(S("x")))])
    with pytest.raises(NameLookupError, match="frobnicate"):
        compile_causal(m, use_cache=False)


# rhs ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(MODELS))
def test_vector_and_scalar_rhs_agree(name):
    cs, cv = compiled(name, "scalar"), compiled(name, "vector")
    assert (cs.mode, cv.mode) == ("scalar", "vector")
    x = sample_state(cs)
    fs, fv = functions(cs), functions(cv)
    np.testing.assert_allclose(fv["rhs"](0.37, x), fs["rhs"](0.37, x), rtol=1e-13, atol=1e-14)


def test_chain_rhs_matches_hand_written_numpy():
    n = 7
    c = compile_causal(chain(n), use_cache=False)
    x = sample_state(c, 3)
    phi, w = x[0::2], x[1::2]
    tau = 1e3 * np.diff(phi)
    a = np.concatenate([tau, [0.0]]) - np.concatenate([[-1.0], tau])
    want = np.empty(2 * n)
    want[0::2], want[1::2] = w, a
    np.testing.assert_allclose(functions(c)["rhs"](0.0, x), want, rtol=1e-13)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_outputs_over_many_points_match_point_by_point(name):
    c = compiled(name)
    fns = functions(c)
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 2.0, 9)
    X = rng.uniform(-0.8, 0.8, (9, c.n_states))
    one = np.array([fns["outputs"](ti, xi) for ti, xi in zip(t, X)])
    if fns["outputs_many"] is None:  # models with numeric system solves go point by point
        assert c.systems
        return
    many = np.column_stack(np.broadcast_arrays(*fns["outputs_many"](t, X)))
    np.testing.assert_allclose(many, one, rtol=1e-14, atol=1e-15)


def test_large_chain_uses_vector_mode():
    assert compile_causal(chain(60), use_cache=False).mode == "vector"
    assert compiled("mass_spring").mode == "scalar"


def test_small_linear_system_is_solved_symbolically_large_numerically():
    assert "_solve(A" not in compiled("coupled2").source
    assert "_solve(A0, b0)" in compiled("coupled4").source


def test_singular_small_linear_system_is_reported_at_compile_time():
    a, b = S("a"), S("b")
    system = LinearSystem((a, b), ((1, 2), (2, 4)), (S("x"), 1))
    m = build("Singular", ["x"], [system, Assign(D("x"), a + b)])
    with pytest.raises(StructureError, match="singular"):
        compile_causal(m, use_cache=False)


# Jacobian ----------------------------------------------------------------------------------
def dense_jacobian(c, fns, t, x):
    J = np.zeros((c.n_states, c.n_states))
    J[list(c.jac_rows), list(c.jac_cols)] = fns["jac"](t, x)
    return J


def fd_jacobian(rhs, t, x, h=1e-6):
    cols = []
    for j in range(len(x)):
        e = np.zeros(len(x))
        e[j] = h
        cols.append((rhs(t, x + e) - rhs(t, x - e)) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_jacobian_matches_central_differences(name):
    """Symbolic (implicit through linear and Newton blocks) vs central differences, 1e-6."""
    c = compiled(name)
    assert c.has_jacobian
    fns = functions(c)
    x = sample_state(c, 7)
    J = dense_jacobian(c, fns, 0.41, x)
    np.testing.assert_allclose(J, fd_jacobian(fns["rhs"], 0.41, x), rtol=1e-6, atol=1e-6)


def test_jacobian_of_linear_model_is_constant_and_sparse():
    c = compile_causal(chain(10), use_cache=False)
    assert c.jac_constant
    # per inertia: dphi/dw, and da/dphi for itself and its neighbours: 20 + 10 + 2*9 entries
    assert len(c.jac_rows) == 10 + 10 + 2 * 9
    assert not compiled("implicit_pair").jac_constant


# parameters --------------------------------------------------------------------------------
def test_parameter_defaults_and_dependent_recomputation():
    c = compile_causal(chain(3), use_cache=False)
    names = list(c.parameter_names)
    assert names[:3] == ["J", "c", "tau0"]
    assert dict(zip(names, c.parameter_defaults))["inertia2.J"] == 1.0
    assert c.parameter_bindings[names.index("inertia2.J")] == "J"
    given = [None] * len(names)
    given[names.index("J")] = 2.5
    given[names.index("inertia3.J")] = 7.0
    values = dict(zip(names, c.parameters(given)))
    assert (values["inertia1.J"], values["inertia2.J"], values["inertia3.J"]) == (2.5, 2.5, 7.0)


def test_overridden_parameter_changes_the_bound_functions():
    c = compiled("mass_spring")
    x = np.array([0.5, -0.2])
    names = list(c.parameter_names)
    given = [None] * len(names)
    given[names.index("k")] = 9.0
    d = functions(c, given)["rhs"](0.0, x)
    assert d[1] == pytest.approx((-9.0 * 0.5 - 0.4 * -0.2) / 1.0, rel=1e-15)


# cache -------------------------------------------------------------------------------------
def test_second_compile_is_a_cache_hit(monkeypatch):
    first = compile_causal(mass_spring())
    assert load_cached(first.key) == first
    import compiler.codegen.generate as gen

    def boom(*args, **kwargs):
        raise AssertionError("generate called on a cache hit")

    monkeypatch.setattr(gen, "generate", boom)
    assert compile_causal(mass_spring()) == first
    with pytest.raises(AssertionError, match="cache hit"):
        compile_causal(mass_spring(k=5.0))  # other content: a miss


def test_key_depends_on_content_not_identity():
    assert cache_mod.causal_key(chain(4)) == cache_mod.causal_key(chain(4))
    assert cache_mod.causal_key(chain(4)) != cache_mod.causal_key(chain(4, c=2e3))
    assert load_cached("0" * 64) is None


def test_cached_model_loads_and_runs_without_sympy(tmp_path):
    c = compile_causal(mass_spring())
    script = (
        "import sys, json\n"
        "from compiler.codegen import load_cached\n"
        "from compiler.runtime import simulate\n"
        f"c = load_cached({c.key!r})\n"
        "r = simulate(c, stop=1.0, method='RK45', progress=False)\n"
        "heavy = [m for m in ('sympy', 'lark', 'networkx') if m in sys.modules]\n"
        "print(json.dumps({'heavy': heavy, 'x': float(r['x'][-1])}))\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env=env, cwd=tmp_path, timeout=60)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["heavy"] == []
    w0, zeta = 2.0, 0.1
    wd = w0 * math.sqrt(1 - zeta ** 2)
    want = math.exp(-zeta * w0) * (math.cos(wd) + zeta * w0 / wd * math.sin(wd))
    assert data["x"] == pytest.approx(want, abs=2e-5)


def test_compiled_model_pickles_without_sympy_objects():
    import pickle

    c = compiled("implicit_pair")
    blob = pickle.dumps(c)
    assert b"sympy" not in blob
    assert pickle.loads(blob) == c


BRANCH_DIVISION = """model BranchDivision
  parameter Real rising = 0 "a zero that only the untaken branch divides by";
  parameter Real a = 3;
  Real x(start = 0, fixed = true);
  Real y(start = 0, fixed = true);
  Real z(start = 0, fixed = true);
equation
  der(x) = if time < rising then a*time/rising else a;
  der(y) = if time < 0.5 then 1 else sqrt(rising - 1)*time + log(rising);
  der(z) = if time < 0.5 then 2 else log(rising) "all of it knowns: the relation's value too";
  annotation(experiment(StopTime = 0.25));
end BranchDivision;
"""


@pytest.mark.parametrize("method", ["DOPRI5", "LSODA"])
def test_a_parameter_division_in_an_untaken_branch_is_not_evaluated(tmp_path, method):
    """Values hoisted out of an if-expression's branch are computed at bind whichever branch
    is taken: a/rising with rising = 0 stopped the run ('divides by zero') though the branch
    never applies (the MSL Trapezoid with its default rising = 0 did). Inside a branch only
    what cannot fail is hoisted now: x = a t, y = t (sqrt and log of negative and zero
    values sit in the other branch). z's whole if-expression reads knowns only (the value of
    `time < 0.5` is one): bound, it was computed before the relations were settled, all false
    at the first binding, and log(0) failed "at the start"; it stays in the equations now:
    z = 2 t."""
    from pshev_dsl import api

    path = tmp_path / "BranchDivision.pshev"
    path.write_text(BRANCH_DIVISION)
    res = api.load(str(path)).simulate(method=method, progress=False)
    np.testing.assert_allclose(res["x"], 3 * res.time, atol=1e-9)
    np.testing.assert_allclose(res["y"], res.time, atol=1e-9)
    np.testing.assert_allclose(res["z"], 2 * res.time, atol=1e-9)


def test_only_what_cannot_fail_is_hoisted_from_a_branch():
    from compiler.codegen.lower import may_fail

    a, b, t = sympy.symbols("a b t")
    assert may_fail(a / b) and may_fail(sympy.sqrt(a)) and may_fail(sympy.log(a))
    assert may_fail(a ** sympy.Rational(1, 3)) and may_fail(sympy.Function("f")(a))
    assert not may_fail(a * b + 2 * a ** 2) and not may_fail(a / 2) and not may_fail(
        sympy.sin(a) * 2 ** a)


def test_the_msl_trapezoid_with_its_default_rising_and_falling(tmp_path):
    """Modelica.Blocks.Sources.Trapezoid(period = 1, width = 0.5), rising = falling = 0 (its
    defaults): a rectangular pulse; its integral over 2 s is 2 x 0.5."""
    from pshev_dsl import api

    path = tmp_path / "TrapTest.mo"
    path.write_text("model TrapTest\n  Modelica.Blocks.Sources.Trapezoid trap(period = 1, "
                    "width = 0.5);\n  Real x(start = 0, fixed = true);\nequation\n"
                    "  der(x) = trap.y;\n  annotation(experiment(StopTime = 2));\n"
                    "end TrapTest;\n")
    res = api.load(str(path)).simulate(progress=False)
    assert res["x"][-1] == pytest.approx(1.0, abs=1e-6)
    on = (res.time % 1.0 > 0.01) & (res.time % 1.0 < 0.49)
    assert np.all(res["trap.y"][on] == 1.0) and np.all(res["trap.y"][(res.time % 1.0) > 0.51] == 0)
