"""A discrete signal connected through an outer connector reaches every reader
(connect equations between discrete variables carry the value away from its definition)."""
import textwrap

from pshev_dsl import api

MODEL = """
package P
  block Src
    parameter Real Ts = 0.01;
    Blocks.Interfaces.IntegerOutput k(start = 1, fixed = true);
  equation
    when sample(0, Ts) then
      k = pre(k) + 1;
    end when;
  end Src;
  block Use
    Blocks.Interfaces.IntegerInput k;
    Blocks.Interfaces.RealOutput y;
  equation
    y = 2*k;
  end Use;
  block Wrap
    Blocks.Interfaces.IntegerOutput k;
    Src src;
    Use use;
  equation
    connect(src.k, k);
    connect(src.k, use.k);
  end Wrap;
  model Top
    Wrap w;
  end Top;
end P;
"""


def test_integer_signal_through_an_outer_connector(tmp_path):
    path = tmp_path / "p.pshev"
    path.write_text(textwrap.dedent(MODEL))
    res = api.load(str(path), "P.Top").simulate(stop=0.05, interval=0.01, progress=False)
    counts = [round(t / 0.01) + 2 for t in res.time]  # fires at 0 (initial sample), 0.01, ...
    assert list(res["w.src.k"]) == counts
    assert list(res["w.use.k"]) == counts and list(res["w.k"]) == counts
    assert list(res["w.use.y"]) == [2 * c for c in counts]


GUARD = """
model Guard "b is computed before the division it guards, in the same when-clause"
  discrete Real b(start = 0, fixed = true);
  discrete Real q(start = 0, fixed = true);
  Real x(start = 0, fixed = true);
equation
  der(x) = 1;
  when sample(0, 0.01) then
    b = if x > 0.015 then 0 else 1;
    q = if b > 0 then 1/b else 0;
  end when;
end Guard;
"""


def test_relations_in_a_when_body_take_their_value_at_the_event(tmp_path):
    path = tmp_path / "g.pshev"
    path.write_text(textwrap.dedent(GUARD))
    m = api.load(str(path))
    assert m.flat().relations == ()  # only the clock generates events
    res = m.simulate(stop=0.05, interval=0.01, progress=False)
    assert list(res["b"]) == [1, 1, 0, 0, 0, 0]
    assert list(res["q"]) == [1, 1, 0, 0, 0, 0]
