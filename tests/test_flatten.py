"""Flattening: extends, modifiers, arrays, connection sets, conditional components, functions."""
import textwrap

import pytest
import sympy

from compiler.flatten import flatten
from pshev_dsl.diagnostics import ArraySizeError, ConnectError, ModifierError, NameLookupError
from pshev_dsl.library import Library


def flat_of(tmp_path, source, name):
    path = tmp_path / "m.pshev"
    path.write_text(textwrap.dedent(source))
    lib = Library([str(tmp_path)])
    lib.add_file(str(path))
    return flatten(lib, name)


def residuals(flat):
    return {sympy.simplify(e.lhs - e.rhs) for e in flat.equations}


BASE = """
connector Pin
  Real v;
  flow Real i;
end Pin;
partial model TwoPin
  Pin p;
  Pin n;
  Real v;
  Real i;
equation
  v = p.v - n.v;
  0 = p.i + n.i;
  i = p.i;
end TwoPin;
model R
  extends TwoPin;
  parameter Real R0 = 1;
  parameter Real R = 2*R0;
equation
  v = R*i;
end R;
model C
  extends TwoPin(v(start = 1, fixed = true));
  parameter Real C = 1;
equation
  C*der(v) = i;
end C;
model G
  Pin p;
equation
  p.v = 0;
end G;
"""


def test_extends_modifiers_and_parameter_bindings(tmp_path):
    flat = flat_of(tmp_path, BASE + """
model Top
  R r(R0 = 3);
  C c(C = 0.5);
  G g;
equation
  connect(r.p, c.p);
  connect(r.n, c.n);
  connect(c.n, g.p);
end Top;
""", "Top")
    r_r = flat.var("r.R")
    assert r_r.variability == "parameter"
    assert r_r.binding == 2 * sympy.Symbol("r.R0")
    assert flat.var("r.R0").binding == 3
    assert flat.var("c.C").binding == sympy.Float(0.5)
    v = flat.var("c.v")
    assert (v.start, v.fixed) == (1, True)
    # balance: every continuous scalar has one equation
    cont = [x for x in flat.variables if x.variability == "continuous"]
    assert len(flat.equations) == len(cont) == 14
    res = residuals(flat)
    S = sympy.Symbol
    # flows at the node {r.p, c.p} sum to zero; at {r.n, c.n, g.p} too
    assert sympy.simplify(S("r.p.i") + S("c.p.i")) in res or \
        sympy.simplify(-S("r.p.i") - S("c.p.i")) in res
    assert any(set(r.free_symbols) == {S("r.n.i"), S("c.n.i"), S("g.p.i")} for r in res)


def test_arrays_for_loops_and_each(tmp_path):
    flat = flat_of(tmp_path, """
model Chain
  parameter Integer n = 3;
  parameter Real k[n] = {1, 2, 3};
  Real x[n](each start = 1, each fixed = true);
equation
  for i in 1:n loop
    der(x[i]) = -k[i]*x[i];
  end for;
end Chain;
""", "Chain")
    assert [v.name for v in flat.variables if v.variability == "continuous"] == \
        ["x[1]", "x[2]", "x[3]"]
    assert flat.var("n").structural
    assert flat.var("k[2]").binding == 2
    assert all(flat.var(f"x[{i}]").start == 1 for i in (1, 2, 3))
    eq = flat.equations[1]
    assert sympy.simplify(eq.lhs - eq.rhs - (sympy.Symbol("der(x[2])")
                          + sympy.Symbol("k[2]") * sympy.Symbol("x[2]"))) == 0


def test_component_arrays_and_array_modifiers(tmp_path):
    flat = flat_of(tmp_path, """
model Mass
  parameter Real m = 1;
  Real x;
equation
  m*der(x) = -x;
end Mass;
model Top
  Mass a[3](m = {1, 2, 3});
  Mass b[2](each m = 5);
end Top;
""", "Top")
    assert [flat.var(f"a[{i}].m").binding for i in (1, 2, 3)] == [1, 2, 3]
    assert flat.var("b[2].m").binding == 5


def test_conditional_component_and_structural_if(tmp_path):
    flat = flat_of(tmp_path, BASE + """
model Top
  parameter Boolean useGround = false;
  R r;
  G g if useGround;
equation
  if useGround then
    connect(r.n, g.p);
  else
    r.n.v = 0;
  end if;
  r.p.v = 1;
end Top;
""", "Top")
    names = {v.name for v in flat.variables}
    assert "g.p.v" not in names
    assert flat.var("useGround").structural


def test_function_inlining(tmp_path):
    flat = flat_of(tmp_path, """
function clip
  input Real u;
  input Real lim = 1;
  output Real y;
algorithm
  y := u;
  if u > lim then
    y := lim;
  end if;
end clip;
model Top
  Real x(start = 0, fixed = true);
equation
  der(x) = clip(2*time, lim = 0.5);
end Top;
""", "Top")
    rhs = flat.equations[0].rhs
    t = sympy.Symbol("time")
    assert float(rhs.subs(t, 0.1)) == pytest.approx(0.2)
    assert float(rhs.subs(t, 1.0)) == pytest.approx(0.5)


def test_relations_become_event_symbols(tmp_path):
    flat = flat_of(tmp_path, """
model Top
  Real x(start = 1, fixed = true);
  Real y;
equation
  der(x) = if x > 0.5 then -1 else 0;
  y = noEvent(if x > 0 then x else 0);
end Top;
""", "Top")
    assert len(flat.relations) == 1
    assert flat.relations[0].expr == sympy.Gt(sympy.Symbol("x"), sympy.Float(0.5))


@pytest.mark.parametrize("source, error, fragment", [
    ("model Top\n  Real x(strat = 1);\nequation\n  x = 1;\nend Top;\n",
     ModifierError, "'strat' is not an attribute of Real"),
    ("model Top\n  Foo x;\nend Top;\n", NameLookupError, "unknown class 'Foo'"),
    ("model Top\n  Real x[2];\nequation\n  x = {1, 2, 3};\nend Top;\n",
     ArraySizeError, "size [2] but the right side has size [3]"),
    ("model Top\n  Real x;\nequation\n  x = y;\nend Top;\n", NameLookupError, "unknown name 'y'"),
])
def test_user_errors_have_spans(tmp_path, source, error, fragment):
    with pytest.raises(error) as info:
        flat_of(tmp_path, source, "Top")
    assert fragment in info.value.message
    assert info.value.span is not None and info.value.span.line >= 2


def test_incompatible_connectors(tmp_path):
    src = BASE + """
connector Flange
  Real phi;
  flow Real tau;
end Flange;
model Top
  R r;
  Flange f;
equation
  connect(r.p, f);
end Top;
"""
    with pytest.raises(ConnectError) as info:
        flat_of(tmp_path, src, "Top")
    assert "cannot connect 'r.p'" in info.value.message
    assert info.value.span.line == src[:src.index("connect(r.p")].count("\n") + 1


def test_value_import_of_a_package_constant(tmp_path):
    flat = flat_of(tmp_path, """
package P
  constant Real c = 2.5;
end P;
model Top
  import P.c;
  Real x(start = 0, fixed = true);
equation
  der(x) = c;
end Top;
""", "Top")
    assert flat.equations[0].rhs == sympy.Float(2.5)


def test_array_of_a_derived_type_keeps_type_attributes_per_element(tmp_path):
    flat = flat_of(tmp_path, """
type Angle = Real(final quantity = "Angle", final unit = "rad");
model Top
  parameter Angle a[2] = {1, 2};
  Real x;
equation
  x = a[1] + a[2];
end Top;
""", "Top")
    assert [flat.var(f"a[{i}]").binding for i in (1, 2)] == [1, 2]
    assert flat.var("a[2]").unit == "rad"


def test_record_binding_gives_each_field_the_other_records_field(tmp_path):
    flat = flat_of(tmp_path, """
record R
  parameter Real a = 2;
  parameter Real b = a*3;
end R;
block B
  parameter R p;
  Real y;
equation
  y = p.a + p.b;
end B;
model Top
  parameter R p(a = 5);
  B blk(p = p);
end Top;
""", "Top")
    S = sympy.Symbol
    assert flat.var("blk.p.a").binding == S("p.a")
    assert flat.var("blk.p.b").binding == S("p.b")


def test_if_statement_assigning_the_output_in_every_branch(tmp_path):
    flat = flat_of(tmp_path, """
function f
  input Real u;
  output Real y;
algorithm
  if u > 0 then
    y := 1;
  else
    y := 2;
  end if;
end f;
model Top
  Real z;
equation
  z = f(time - 0.5);
end Top;
""", "Top")
    rhs = flat.equations[0].rhs
    t = sympy.Symbol("time")
    assert (rhs.subs(t, 1.0), rhs.subs(t, 0.0)) == (1, 2)
