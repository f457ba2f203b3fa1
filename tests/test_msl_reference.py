"""MSL reference results: Examples.First, written with our library, against reference/msl/First.csv.

The rule is the MSL regression rule (tests/helpers.py, same as shared/tools/compare_csv.py):
every compared signal within 2e-3 of the reference signal's range at every reference time.
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from helpers import (MSL_REFERENCE, SHARED, compare_with_reference, format_outcome, read_csv,
                     read_signal_list)

TOL = 2e-3


def reference(name):
    """(reference columns, compared signal names) of an MSL example, or skip if not available."""
    csv_path = MSL_REFERENCE / f"{name}.csv"
    signals_path = MSL_REFERENCE / f"{name}.signals.txt"
    if not (csv_path.is_file() and signals_path.is_file()):
        pytest.skip(f"MSL reference data not found at {MSL_REFERENCE} (the shared/ folder beside "
                    f"the project holds them)")
    return read_csv(csv_path), read_signal_list(signals_path)


def simulate_first(**options):
    from pshev_dsl import api

    return api.load("Examples.First").simulate(**options)


def test_first_matches_msl_reference():
    ref, signals = reference("First")
    res = simulate_first(start=0.0, stop=1.0, interval=5e-4, tolerance=1e-8)
    outcome = compare_with_reference(res, ref, signals, TOL)
    assert all(ok for ok, _ in outcome.values()), format_outcome(outcome)
    # the comparison must be sharp enough to notice a 1 % error in a compared signal
    spoiled = {"time": res.time, **{s: np.asarray(res[s]) for s in signals}}
    spoiled["damper.w_rel"] = spoiled["damper.w_rel"] * 1.01
    assert not compare_with_reference(spoiled, ref, ["damper.w_rel"], TOL)["damper.w_rel"][0]


def test_first_with_experiment_defaults_matches_msl_reference():
    ref, signals = reference("First")
    res = simulate_first()  # StopTime=1.0, Interval=0.001 from the model's experiment annotation
    assert res.time[-1] == pytest.approx(1.0)
    assert np.diff(res.time)[:10] == pytest.approx(np.full(10, 1e-3))
    outcome = compare_with_reference(res, ref, signals, TOL)
    assert all(ok for ok, _ in outcome.values()), format_outcome(outcome)


def test_first_csv_passes_the_shared_compare_tool(tmp_path):
    ref, _ = reference("First")
    tool = SHARED / "tools" / "compare_csv.py"
    if not tool.is_file():
        pytest.skip(f"compare tool not found at {tool}")
    res = simulate_first(start=0.0, stop=1.0, interval=5e-4, tolerance=1e-8)
    out = tmp_path / "First.csv"
    res.to_csv(str(out))
    header = out.read_text().splitlines()[0]
    assert header.startswith('"time",'), header
    run = subprocess.run([sys.executable, str(tool), str(out), str(MSL_REFERENCE / "First.csv"),
                          "--signals", str(MSL_REFERENCE / "First.signals.txt")],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
