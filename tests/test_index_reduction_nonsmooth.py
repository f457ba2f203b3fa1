"""Index reduction through abs(): d|v|/dt = sign(v) dv/dt, not sympy's complex formula."""
import math
import textwrap

import pytest

from pshev_dsl import api

MODEL = """
model JerkOfAbs
  Real x(start = 0, fixed = true);
  Real v(start = 3, fixed = true);
  Real a;
  Real j;
equation
  v = der(x);
  a = der(v);
  j = der(a);
  a = -v*abs(v);
end JerkOfAbs;
"""


def test_jerk_through_abs_matches_the_analytic_solution(tmp_path):
    path = tmp_path / "jerk.pshev"
    path.write_text(textwrap.dedent(MODEL))
    res = api.load(str(path)).simulate(stop=1.0, interval=0.25, tolerance=1e-10,
                                       method="Radau", progress=False)
    for t, v, j in zip(res.time, res["v"], res["j"]):
        v_exact = 3 / (1 + 3 * t)  # v' = -v^2 for v > 0
        assert v == pytest.approx(v_exact, rel=1e-6)
        assert j == pytest.approx(2 * v_exact ** 3, rel=1e-5)  # j = -2 v a = 2 v^3
    assert math.isfinite(res["j"][-1])
