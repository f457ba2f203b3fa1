"""The event code on user models: an undriven top-level input read only in a when-clause is
held at its start (as in the continuous equations), and a reinit of a non-state is an error at
its when-clause."""
from __future__ import annotations

import numpy as np
import pytest

SOURCE = """model InputWhen
  input Real u(start = 2);
  discrete Real y(start = 0, fixed = true);
equation
  when sample(0, 0.01) then
    y = pre(y) + u;
  end when;
end InputWhen;
"""

BAD_REINIT = """model ReinitAlgebraic
  Real x(start = 0, fixed = true);
  Real y;
equation
  der(x) = 1;
  y = 2*x;
  when x > 0.5 then
    reinit(y, 0);
  end when;
end ReinitAlgebraic;
"""


def test_an_undriven_input_read_in_a_when_clause_is_held_at_its_start(tmp_path):
    from pshev_dsl import api

    path = tmp_path / "input_when.pshev"
    path.write_text(SOURCE)
    res = api.load(str(path)).simulate(start=0.0, stop=0.055, interval=1e-3, progress=False)
    # y gains u = 2 at each sample 0, 0.01, ..., 0.05: 12 at the end
    assert res["y"][-1] == pytest.approx(12.0)
    assert np.all(np.diff(res["y"]) >= 0)
    assert any("not driven" in n for n in res.stats.notes)


def test_reinit_of_a_variable_that_is_not_a_state_is_located(tmp_path):
    from pshev_dsl import api
    from pshev_dsl.diagnostics import PshevError

    path = tmp_path / "reinit.pshev"
    path.write_text(BAD_REINIT)
    with pytest.raises(PshevError) as err:
        api.load(str(path)).compiled()
    assert "is not a state" in err.value.message
    assert err.value.span is not None and err.value.span.line == 7
