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


CLUTCH_BEHIND_A_SPRING = """model ClutchBehindSpring "a clutch between a massless spring end and an inertia"
  Modelica.Mechanics.Rotational.Components.Inertia ring(J = 0.5, w(start = 5));
  Modelica.Mechanics.Rotational.Components.SpringDamper shaft(c = 5e3, d = 20);
  Modelica.Mechanics.Rotational.Components.Clutch clutch(fn_max = 2000);
  Modelica.Mechanics.Rotational.Components.Inertia vehicle(J = 20, w(start = 0));
  Modelica.Blocks.Sources.Step press(height = 1, startTime = 0.5);
equation
  connect(ring.flange_b, shaft.flange_a);
  connect(shaft.flange_b, clutch.flange_a);
  connect(clutch.flange_b, vehicle.flange_a);
  connect(press.y, clutch.f_normalized);
  annotation(experiment(StopTime = 1));
end ClutchBehindSpring;
"""


def test_a_mode_that_needs_another_causalization_is_named(tmp_path):
    """The clutch's path parameter sa is solved from `tau = if locked then sa*unitTorque else
    ...` (tau is the spring's): with the clutch free its coefficient is 0. That was "division
    by zero" with no equation; it names the equation, the variable and why (pshev keeps one
    causalization for every mode)."""
    path = tmp_path / "ClutchBehindSpring.mo"
    path.write_text(CLUTCH_BEHIND_A_SPRING)
    with pytest.raises(SimulationError) as err:
        api.load(str(path)).simulate(progress=False)
    e = err.value
    assert "division by zero in the equation tau = if locked then sa*unitTorque" in e.message
    assert "(computing clutch.sa); the equation is solved for clutch.sa, whose coefficient " \
           "is 0 in this branch of an if-expression" in e.message
    assert e.span is not None and e.span.file.endswith("Components.pshev")
