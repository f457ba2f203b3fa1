"""An override replaces a parameter's binding whatever the binding's form, and reaches every
parameter bound to it; the bindings that are not overridden are computed as written.

Found in session 6: `p = (binding) if g is None else g` was written without the parentheses,
so a binding that is itself an if-expression, `k = if cs == 1 then 1 else 2`, parsed as
`1 if cs == 1 else (2 if g is None else g)`: `--param k=2` was silently ignored while cs = 1.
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


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    path = tmp_path_factory.mktemp("bindings") / "Bound.pshev"
    path.write_text(MODEL)
    return api.load(str(path), model="Bound")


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
