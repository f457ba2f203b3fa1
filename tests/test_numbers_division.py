"""A division by zero names the equation, its source line and the time (it was a traceback
in the generated `bind`, or "'ComplexInfinity' in zoo" with no location); the CLI exits 2
with the rows before the failure written, marked partial."""
from __future__ import annotations

import pytest

from helpers import model_path, read_csv
from pshev_dsl import api, cli
from pshev_dsl.diagnostics import SimulationError

MODELS = model_path("numbers.pshev")


def _line_of(text: str) -> int:
    """The line of numbers.pshev that holds `text` (the models' lines move as it grows)."""
    lines = open(MODELS).read().splitlines()
    return next(i for i, line in enumerate(lines, 1) if text in line)


CASES = [("DivideAtEvent", "y = 1/d", _line_of("    y = 1/d;")),
         ("DivideByIf", "y = 1/(if time < 0.5", _line_of("    y = 1/(if time < 0.5"))]


@pytest.mark.parametrize("method", ["auto", "LSODA", "RK45", "Radau"])
@pytest.mark.parametrize("name, equation, line", CASES)
def test_a_division_by_zero_names_the_equation_line_and_time(name, equation, line, method):
    model = api.load(MODELS, model=f"Numbers.{name}")
    with pytest.raises(SimulationError) as err:
        model.simulate(stop=1.0, method=method, progress=False)
    e = err.value
    assert "at time 0.5:" in e.message and "division by zero" in e.message
    assert f"the equation {equation}" in e.message
    assert e.span is not None and e.span.line == line
    assert e.span.file.endswith("numbers.pshev")
    assert 0.495 < e.partial.time[-1] <= 0.5  # the rows before the failure


@pytest.mark.parametrize("name, equation, line", CASES)
def test_the_cli_exits_2_without_a_traceback(name, equation, line, tmp_path, capsys):
    out = tmp_path / "r.csv"
    code = cli.main(["simulate", MODELS, "--model", f"Numbers.{name}", "--stop", "1",
                     "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert f"numbers.pshev:{line}:" in err and equation in err and "0.5" in err
    assert "partial" in err
    assert 0.495 < read_csv(out)["time"][-1] <= 0.5
