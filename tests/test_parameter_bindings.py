"""An override replaces a parameter's binding whatever the binding's form, and reaches every
parameter bound to it; the bindings that are not overridden are computed as written.

Found in session 6: `p = (binding) if g is None else g` was written without the parentheses,
so a binding that is itself an if-expression, `k = if cs == 1 then 1 else 2`, parsed as
`1 if cs == 1 else (2 if g is None else g)`: `--param k=2` was silently ignored while cs = 1.
A `final` parameter keeps its declaration's value: a new value is refused (it was taken).
"""
import pytest

from pshev_dsl import api

MODEL = """block Sub
  parameter Integer rs = 1;
  Real y(start = 0, fixed = true);
equation
  der(y) = if rs == 1 then 1 else 2;
end Sub;
model Bound
  parameter Integer cs = 1;
  parameter Integer k = if cs == 1 then 1 else 2;
  parameter Real r = if cs == 1 then 0.5 elseif cs == 2 then 1.5 else 2.5;
  parameter Integer m = cs;
  Sub s1(rs = k);
  Sub s2(rs = m);
  Real x(start = 0, fixed = true);
  Real z(start = 0, fixed = true);
equation
  der(x) = if k == 1 then 1 else 2;
  der(z) = r;
  annotation(experiment(StopTime = 1));
end Bound;
"""


def written(factory, name: str, text: str):
    """The model text as <name>.pshev in a fresh folder."""
    path = factory.mktemp(name.lower()) / f"{name}.pshev"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    return api.load(str(written(tmp_path_factory, "Bound", MODEL)), model="Bound")


# (overrides, x(1), s1.y(1), s2.y(1), z(1)): each state grows at its rate 1 or 2 (z at r) for
# one second, so its final value is the rate the parameters select
CASES = [
    ({}, 1, 1, 1, 0.5),
    ({"cs": 2}, 2, 2, 2, 1.5),
    ({"cs": 3}, 2, 2, 2, 2.5),
    ({"k": 2}, 2, 2, 1, 0.5),  # the if-expression binding replaced: silently 1 before
    ({"r": 4.0}, 1, 1, 1, 4.0),
    ({"cs": 2, "k": 1}, 1, 1, 2, 1.5),
    ({"m": 2}, 1, 1, 2, 0.5),
    ({"s1.rs": 2}, 1, 2, 1, 0.5),
]


@pytest.mark.parametrize("overrides, x, y1, y2, z", CASES)
def test_the_override_or_the_binding_selects_the_rate(model, overrides, x, y1, y2, z):
    res = model.simulate(params=overrides, progress=False)
    got = [res[n][-1] for n in ("x", "s1.y", "s2.y", "z")]
    assert got == pytest.approx([x, y1, y2, z], abs=1e-9)


FINAL = """block Sub
  parameter Integer rs = 1;
  Real y(start = 0, fixed = true);
equation
  der(y) = rs;
end Sub;
model Finals
  parameter Real a = 1;
  final parameter Real b = 2*a;
  Sub s(final rs = 2);
  Real x(start = 0, fixed = true);
equation
  der(x) = a + b;
  annotation(experiment(StopTime = 1));
end Finals;
"""


@pytest.fixture(scope="module")
def finals(tmp_path_factory):
    return written(tmp_path_factory, "Finals", FINAL)


def test_a_final_parameter_follows_its_binding(finals):
    """b = 2*a follows an override of a: x(1) = a + 2a."""
    res = api.load(str(finals), model="Finals").simulate(params={"a": 2.0}, progress=False)
    assert res["x"][-1] == pytest.approx(6.0, abs=1e-9)
    assert res["s.y"][-1] == pytest.approx(2.0, abs=1e-9)


@pytest.mark.parametrize("name, line, col", [("b", 9, 24), ("s.rs", 10, 9)])
def test_a_final_parameter_refuses_a_new_value_with_its_declaration(finals, name, line, col):
    """Modelica 7.2.6: a final element is not modified; FMI: a calculatedParameter. A new
    value is refused with the declaration's place (the `final` prefix or the `final`
    modifier); its own value is accepted."""
    from pshev_dsl.diagnostics import PshevError

    model = api.load(str(finals), model="Finals")
    with pytest.raises(PshevError, match=rf"parameter '{name}' is final \(made final at "
                                         rf".*Finals.pshev:{line}:{col}\)"):
        model.simulate(params={name: 5.0}, progress=False)
    own = {"b": 2.0, "s.rs": 2}[name]
    assert model.simulate(params={name: own}, progress=False)["x"][-1] == pytest.approx(3.0)


def test_the_cli_refuses_a_final_parameter_with_status_2(finals, capsys):
    from pshev_dsl.cli import main

    assert main(["simulate", str(finals), "--model", "Finals", "--param", "b=5", "--out", str(finals) + ".csv"]) == 2
    assert "parameter 'b' is final" in capsys.readouterr().err


STARTS = """model Starts
  parameter Real a = 2;
  Real x(start = 1, fixed = true);
  Real v(start = 0.5);
  Real y(start = 1);
equation
  der(x) = -a*x;
  der(v) = -v;
  y^3 + y = x "y from Newton, started at y.start";
  annotation(experiment(StopTime = 1));
end Starts;
"""


@pytest.fixture(scope="module")
def starts(tmp_path_factory):
    return written(tmp_path_factory, "Starts", STARTS)


def test_a_start_value_given_as_name_start_is_used(starts):
    """x.start (fixed) and v.start (a free state's start) as OpenModelica's -override takes
    them: x = 2.5 exp(-a t), v = 3 exp(-t); y.start (Newton's guess) leaves the root y^3 + y =
    x unchanged."""
    import numpy as np

    model = api.load(str(starts))
    res = model.simulate(params={"x.start": 2.5, "v.start": 3.0, "y.start": 0.1, "a": 1.0},
                         progress=False)
    t = res.time
    np.testing.assert_allclose(res["x"], 2.5 * np.exp(-t), rtol=1e-5)
    np.testing.assert_allclose(res["v"], 3.0 * np.exp(-t), rtol=1e-5)
    y = res["y"]
    np.testing.assert_allclose(y ** 3 + y, res["x"], rtol=1e-9)
    base = model.simulate(progress=False)
    np.testing.assert_allclose(base["x"], np.exp(-2 * base.time), rtol=1e-5)


def test_a_compiled_model_refuses_a_start_value_with_the_way_to_give_it(starts):
    from compiler.runtime import simulate
    from pshev_dsl.diagnostics import PshevError

    compiled = api.load(str(starts)).compiled()
    with pytest.raises(PshevError, match=r"'x.start' is the start value of x, which the "
                                         r"compiled model has built in: pshev simulate --param"):
        simulate(compiled, params={"x.start": 2.0}, progress=False)


@pytest.mark.parametrize("value", [True, float("nan"), float("inf"), "2"])
def test_a_start_value_that_is_not_a_finite_number_is_refused(starts, value):
    """x.start=true was a TypeError traceback from the flattening; nan and inf ran into the
    initialization or the integrator. They are refused, naming the start value."""
    from pshev_dsl.diagnostics import UsageError

    with pytest.raises(UsageError, match=r"the start value 'x.start' needs a finite number"):
        api.load(str(starts)).simulate(params={"x.start": value}, progress=False)
