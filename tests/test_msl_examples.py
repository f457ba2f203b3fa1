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
    "Modelica.Mechanics.Rotational.Examples.LossyGearDemo2":
        "runs through its singular configurations (continuous signals within 4.4e-6), but "
        "from 0.3083 to 0.3331 s, both elements at rest, it puts the gear at its holding "
        "limit where Dymola puts the bearing: bearingFriction.startForward 0 against 1",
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
ERRORS: dict = {}  # examples that stop with an error message (no result to compare)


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


def test_lossy_gear_demo2_runs_through_its_singular_configurations():
    """Both frictions are stuck at t = 0 and lock together again at 0.0636 and 0.3083 s: the
    split of the torque between them is not unique, the locked system singular. The event
    iteration then searches the mode configurations (Hybrid.from_singular): at the start
    both elements starting backward, as the reference; at 0.0636 s, where no configuration
    is consistent with the relations as evaluated, the bearing held at its limit (its
    `sa > tau0_max` exactly at the boundary, sa = tau0_max: stuck at the limit and sliding
    at zero acceleration are one state), gear stuck, as the reference. The motion is the
    reference's (within 4.4e-6 of the range); the run ends at 0.5 s."""
    from pshev_dsl import api

    name = "Modelica.Mechanics.Rotational.Examples.LossyGearDemo2"
    res = api.load(name).simulate(stop=0.5, interval=5e-4, event_points=True, progress=False)
    assert res.time[-1] == 0.5
    ref, signals = reference(name)
    outcome = compare_with_reference(res, ref, signals)
    assert [s for s, (ok, _) in outcome.items() if not ok] == \
        ["bearingFriction.startForward"], format_outcome(outcome)
    t, w = np.asarray(res.time), np.asarray(res["Inertia2.w"])
    bearing, gear = np.asarray(res["bearingFriction.mode"]), np.asarray(res["gear.mode"])
    assert res["bearingFriction.startBackward"][0] == 1 and gear[3] == -1
    rest = (t > 0.0636) & (t < 0.2303)  # both hold: at rest, the bearing labelled forward
    assert np.max(np.abs(w[rest])) < 1e-9 and np.all(bearing[rest] == 1) and \
        np.all(gear[rest] == 0)
    breakaway = t[np.argmax((t > 0.1) & (gear == 1))]  # the reference's: 0.230374016 s
    assert abs(breakaway - 0.230374016) < 1e-6
    forward = np.asarray(res["bearingFriction.startForward"])
    miss = (t > 0.3084) & (t < 0.3331)  # the difference: ours holds the gear at its limit
    assert np.all(forward[miss] == 0) and np.all(forward[(t > 0.3332) & (t < 0.456)] == 1)
