"""Parameters with fixed = false (Modelica 3.6, 8.6): unknowns of the initialization, computed
by initial equations, constant afterwards; parameters bound to them follow."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pshev_dsl import api
from pshev_dsl.diagnostics import InitializationError, PshevError

FREE = """\
model Free
  parameter Real k = 2;
  parameter Real p(fixed = false, start = 1) "p^2 = k x(0), the positive root from start 1";
  parameter Real q = 3 * p "bound to p: known after the initialization";
  Real x(start = 3, fixed = true);
  Real y;
initial equation
  p^2 = k * x;
equation
  der(x) = -x;
  y = q * x;
end Free;
"""


def _load(tmp_path, text, name="Free"):
    f = tmp_path / f"{name}.mo"
    f.write_text(text)
    return api.load(str(f), model=name)


def test_the_initial_equation_computes_the_parameter(tmp_path):
    res = _load(tmp_path, FREE).simulate(stop=2.0, interval=0.01, tolerance=1e-10,
                                         progress=False)
    t, p = np.asarray(res.time), np.asarray(res["p"])
    assert np.all(p == p[0])  # constant after the initialization, exactly
    assert p[0] == pytest.approx(math.sqrt(6), rel=1e-10)
    assert np.all(np.asarray(res["q"]) == 3 * p[0])
    assert np.max(np.abs(np.asarray(res["y"]) - 3 * math.sqrt(6) * 3 * np.exp(-t))) < 1e-7


def test_a_parameter_value_of_k_changes_it(tmp_path):
    res = _load(tmp_path, FREE).simulate(stop=0.1, params={"k": 6.0}, progress=False)
    assert res["p"][-1] == pytest.approx(math.sqrt(18), rel=1e-10)


@pytest.mark.parametrize("decl, needle", [
    ("parameter Real n(fixed = false) = 2;", "write the binding as an initial equation"),
    ("parameter Integer n(fixed = false) = 2;", "write the binding as an initial equation"),
])
def test_refusals(tmp_path, decl, needle):
    text = f"model Bad\n  {decl}\n  Real x(start = 1, fixed = true);\nequation\n" \
           "  der(x) = -x;\nend Bad;\n"
    with pytest.raises(PshevError) as e:
        _load(tmp_path, text, "Bad").simulate(stop=0.1, progress=False)
    assert needle in str(e.value) and e.value.span is not None and e.value.span.line == 2


# Integer and Boolean parameters, discrete variables ------------------------------------------
CORPUS = Path(__file__).resolve().parent / "corpus"


def _corpus(name):
    return api.load(str(CORPUS / f"{name}.mo"), model=name)


@pytest.mark.parametrize("x0", [2.6, 1.2])
def test_integer_and_boolean_parameters_are_computed_by_the_initial_equations(x0):
    """n = integer(2 x0), decay = x0 > 2, m = 2 n, q = m/2: x0 = 2.6 gives n = 5 and decay,
    x = 2.6 exp(-5 t); x0 = 1.2 gives n = 2 and growth, x = 1.2 exp(t). Constant, exactly."""
    res = _corpus("InitFixedFalseParameters").simulate(
        stop=1.0, interval=0.01, tolerance=1e-10, params={"x0": x0}, progress=False)
    t = np.asarray(res.time)
    n, decay = int(2 * x0), x0 > 2
    for name, want in (("n", n), ("decay", decay), ("m", 2 * n), ("q", n)):
        assert np.all(np.asarray(res[name]) == want), name
    x = x0 * np.exp((-n if decay else 1) * t)
    assert np.max(np.abs(np.asarray(res["x"]) - x) / x) < 1e-8
    assert np.max(np.abs(np.asarray(res["y"]) - n * x) / x) < 1e-8
    assert not [m for m in res.stats.notes if "fixed = false" in m]


def test_discrete_variables_with_fixed_false_start_from_the_initial_equations():
    """k = integer(5.2) = 5, T0 = 2.5, on: x decays at rate 5 until it is 1 (t1 = ln(2.6)/5),
    then k = 4, T0 = t1, on = false and x decays at rate 1."""
    res = _corpus("InitFixedFalseDiscrete").simulate(stop=1.0, interval=0.01,
                                                     tolerance=1e-10, progress=False)
    t1 = math.log(2.6) / 5
    assert (res["k"][0], res["T0"][0], res["on"][0]) == (5, 2.5, 1)
    assert (res["k"][-1], res["on"][-1]) == (4, 0)
    assert res["T0"][-1] == pytest.approx(t1, abs=1e-9)
    assert res["x"][-1] == pytest.approx(math.exp(-(1 - t1)), rel=1e-8)


UNSET = """\
model Unset
  parameter Integer n(fixed = false, start = 3);
  discrete Integer k(start = 2, fixed = false);
  Real x(start = 1, fixed = true);
equation
  when x < 0.5 then
    k = pre(k) + 1;
  end when;
  der(x) = -n*k*x;
end Unset;
"""


def test_an_undetermined_fixed_false_value_keeps_its_start_with_a_note(tmp_path):
    res = _load(tmp_path, UNSET, "Unset").simulate(stop=0.2, interval=0.01, tolerance=1e-10,
                                                  progress=False)
    t1 = math.log(2) / 6  # x = exp(-6 t) until it is 0.5, then exp(-9 (t - t1))/2
    assert res["x"][-1] == pytest.approx(0.5 * math.exp(-9 * (0.2 - t1)), rel=1e-8)
    notes = [m for m in res.stats.notes if "declared with fixed = false" in m]
    assert len(notes) == 1 and "n = 3, k = 2" in notes[0], res.stats.notes
    with pytest.raises(InitializationError) as e:
        _load(tmp_path, UNSET, "Unset").simulate(stop=0.2, strict_init=True, progress=False)
    assert "nothing determines the values of n, k (declared with fixed = false)" in str(e.value)
