"""`when {c1, c2}` fires on each element's rising edge (Modelica 8.3.5), and pre()/edge()
need a variable."""
import textwrap

import pytest

from pshev_dsl import api
from pshev_dsl.diagnostics import TypeMismatchError

COUNTER = """
model Counter
  discrete Integer n(start = 0, fixed = true);
  Real x(start = 0, fixed = true);
equation
  der(x) = 1;
  when {x > 0.32, x > 0.61, time > 0.83} then
    n = pre(n) + 1;
  end when;
end Counter;
"""


def load(tmp_path, text):
    path = tmp_path / "m.pshev"
    path.write_text(textwrap.dedent(text))
    return api.load(str(path))


def test_vector_condition_fires_on_every_element(tmp_path):
    res = load(tmp_path, COUNTER).simulate(stop=1.0, interval=0.05, progress=False)
    expected = [sum(t > s for s in (0.32, 0.61, 0.83)) for t in res.time]
    assert list(res["n"]) == expected


def test_edge_of_an_expression_is_refused(tmp_path):
    m = load(tmp_path, """
model Bad
  Boolean up = time > 0.5;
  discrete Integer k(start = 0, fixed = true);
equation
  when edge(not up) then
    k = pre(k) + 1;
  end when;
end Bad;
""")
    with pytest.raises(TypeMismatchError) as info:
        m.flat()
    assert "edge() needs a variable" in info.value.message
    assert info.value.span.line == 6
