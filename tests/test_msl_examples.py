"""The MSL examples written under their MSL names (models/Modelica/**/Examples) against the
MAP-LIB reference results (tests/reference/msl, trimmed), by the MSL rule of
shared/tools/compare_csv.py: each compared signal within 2e-3 of its reference range.

Which examples pass and which do not (and why) is docs/msl.md; `python tests/msl_examples.py`
prints the table's figures. A few examples run by default (one or more per library); the rest
are marked slow. The known failures are strict xfails, so a fix shows up.
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from pshev_dsl.diagnostics import PshevError

from helpers import SHARED, compare_with_reference, format_outcome
from msl_examples import EXAMPLES, REFERENCE, reference, run

FAST = {
    "Modelica.Thermal.HeatTransfer.Examples.TwoMasses",
    "Modelica.Electrical.Analog.Examples.Resistor",
    "Modelica.Mechanics.Rotational.Examples.ElasticBearing",
    "Modelica.Mechanics.Rotational.Examples.LossyGearDemo3",
    "Modelica.Mechanics.Translational.Examples.Damper",
    "Modelica.Blocks.Examples.InverseModel",
    "Modelica.Blocks.Examples.LogicalNetwork1",
    "Modelica.Electrical.Analog.Examples.CauerLowPassAnalog",
    "Modelica.Electrical.Analog.Examples.OpAmps.Adder",
    "Modelica.Mechanics.Translational.Examples.PreLoad",
    "Modelica.Electrical.Analog.Examples.OpAmps.SchmittTrigger",  # out.v exactly +-15
}

# example -> what it needs (docs/msl.md says more)
KNOWN_FAILURES = {
    "Modelica.Mechanics.Translational.Examples.Friction":
        "stop2 hits its stop at 0.0605970956 s (the exact crossing: scipy DOP853 at 1e-12 gives "
        "0.0605970956085); Dymola's event is 1.4e-7 s earlier, so at that reference instant its "
        "after-value v = 0 meets our before-value -6.1 m/s",
    "Modelica.Mechanics.Translational.Examples.HeatLosses":
        "at the stop (0.4285 s) reinit(v, 0) keeps the other states: Dymola's include "
        "springDamper1.v_rel (mass3 stops too), ours mass3.v (mass3 runs into the damper)",
    "Modelica.Electrical.Analog.Examples.OpAmps.SignalGenerator":
        "switches at the reference's times (within 1e-6 s), but the Schmitt trigger's jump is "
        "no event in pshev (smooth(0, ...) raises none), so our result has no after-row at "
        "the reference's event instants and out.i's jump is compared there",
}
ERRORS = {  # examples that stop with an error message (no result to compare)
    "Modelica.Mechanics.Rotational.Examples.LossyGearDemo2":
        "both frictions lock together again at 0.0636 s: their linear system is singular and "
        "no other mode configuration is consistent (the start one is left as Dymola does)",
}


def _params():
    for name in EXAMPLES:
        marks = [] if name in FAST else [pytest.mark.slow]
        if name in KNOWN_FAILURES:
            # a known miss fails its comparison; any error instead is a new problem
            marks.append(pytest.mark.xfail(reason=KNOWN_FAILURES[name], strict=True,
                                           raises=AssertionError))
        if name in ERRORS:  # an example that stops with a message of pshev's own
            marks.append(pytest.mark.xfail(reason=ERRORS[name], strict=True, raises=PshevError))
        yield pytest.param(name, marks=marks, id=name.replace("Modelica.", ""))


@pytest.mark.parametrize("name", list(_params()))
def test_example_matches_its_msl_reference(name):
    outcome, _ = run(name)
    assert all(ok for ok, _ in outcome.values()), f"{name}:\n{format_outcome(outcome)}"


def test_every_listed_example_has_a_trimmed_reference():
    for name in EXAMPLES:
        ref, signals = reference(name)
        assert signals and all(s in ref for s in signals), name
        assert len(ref["time"]) <= 1300, name  # trimmed (tests/reference/trim_references.py)
        assert np.all(np.diff(ref["time"]) >= 0), name


def test_preload_fails_on_our_grid_and_passes_at_the_reference_instants():
    """The reference's row at 1.754e-7 s (Dymola's first contact event) falls between our
    grid rows at 5.9e-13 s and 7.7e-4 s: interpolated there our result is 4 % of the range
    off; at the reference's own instants (dense output) it is within 2e-3."""
    name = "Modelica.Mechanics.Translational.Examples.PreLoad"
    grid, res = run(name, at_reference=False)
    assert not grid["outerContactA.v_rel"][0] and grid["outerContactA.v_rel"][1] > 0.03
    at, res = run(name, at_reference=True)
    assert all(ok for ok, _ in at.values()), format_outcome(at)
    assert at["outerContactA.v_rel"][1] < 1e-4
    assert 1.75410653e-07 in set(res.time.tolist())  # the reference instant itself


def test_comparison_is_sharp_enough_to_see_a_one_percent_error():
    name = "Modelica.Mechanics.Rotational.Examples.ElasticBearing"
    outcome, res = run(name)
    ref, signals = reference(name)
    spoiled = {"time": res.time, **{s: np.asarray(res[s]) for s in signals}}
    spoiled["load.w"] = spoiled["load.w"] * 1.01
    again = compare_with_reference(spoiled, ref, signals)
    assert all(ok for ok, _ in outcome.values())
    assert not again["load.w"][0] and again["springDamper.phi_rel"][0]


def test_result_csv_passes_the_shared_compare_tool(tmp_path):
    tool = SHARED / "tools" / "compare_csv.py"
    if not tool.is_file():
        pytest.skip(f"compare tool not found at {tool}")
    name = "Modelica.Electrical.Analog.Examples.CauerLowPassAnalog"
    _, res = run(name)
    out = tmp_path / "result.csv"
    res.to_csv(str(out))
    done = subprocess.run([sys.executable, str(tool), str(out), str(REFERENCE / f"{name}.csv"),
                           "--signals", str(REFERENCE / f"{name}.signals.txt")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_lossy_gear_demo2_leaves_its_singular_start_configuration_as_dymola():
    # At t = 0 both frictions are stuck (a singular linear system for their path
    # parameters); the event iteration at the start searches the mode configurations and
    # takes both elements starting backward, as the reference (bearingFriction.startBackward
    # at t = 0). The run then stops at 0.0636 s, where both lock together again (a singular
    # configuration no other one replaces; docs/msl.md): up to there the result meets the
    # reference by the 2e-3 rule.
    from pshev_dsl import api
    from pshev_dsl.diagnostics import SimulationError

    name = "Modelica.Mechanics.Rotational.Examples.LossyGearDemo2"
    with pytest.raises(SimulationError, match="singular at time 0.0635") as info:
        api.load(name).simulate(stop=0.5, interval=5e-4, event_points=True, progress=False)
    part = info.value.partial
    assert part.time[-1] > 0.063
    ref, signals = reference(name)
    keep = np.asarray(ref["time"]) < part.time[-1] - 1e-3
    early = {k: np.asarray(v)[keep] for k, v in ref.items()}
    outcome = compare_with_reference(part, early, signals)
    assert all(ok for ok, _ in outcome.values()), format_outcome(outcome)
    assert part["bearingFriction.startBackward"][0] == 1 and part["gear.mode"][3] == -1
