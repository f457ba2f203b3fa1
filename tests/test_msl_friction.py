"""The MSL examples Friction and CoupledClutches (Rotational.Clutch/Brake with the friction
state machine, a mixed system) written with our library reproduce the MSL reference results
(reference/msl, Dymola, DASSL 1e-6) under the comparison rule of tools/compare_csv.py."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import (MSL_REFERENCE, compare_with_reference, format_outcome, read_csv,
                     read_signal_list)


def run(name):
    from pshev_dsl import api

    # the reference rows include the event instants; so do ours (before and after)
    return api.load(f"Examples.{name}").simulate(interval=5e-4, event_points=True,
                                                 progress=False)


@pytest.fixture(scope="module", params=["Friction", "CoupledClutches"])
def case(request):
    name = request.param
    if not (MSL_REFERENCE / f"{name}.csv").exists():
        pytest.skip(f"MSL reference data not found at {MSL_REFERENCE} (the shared/ folder "
                    "beside the project)")
    ref = read_csv(MSL_REFERENCE / f"{name}.csv")
    return name, run(name), ref, read_signal_list(MSL_REFERENCE / f"{name}.signals.txt")


def test_reproduces_the_msl_reference(case):
    name, res, ref, signals = case
    outcome = compare_with_reference(res, ref, signals)
    assert all(ok for ok, _ in outcome.values()), f"{name}:\n{format_outcome(outcome)}"


def test_mode_switching_times_match_the_reference(case):
    """Each mode switch of the reference happens within 1e-4 s in our result."""
    name, res, ref, signals = case
    for sig in (s for s in signals if s.endswith(".mode")):
        def switches(t, v):
            k = np.flatnonzero(np.diff(v) != 0) + 1
            return t[k], v[k]
        t_ref, v_ref = switches(ref["time"], ref[sig])
        t_res, v_res = switches(res.time, res[sig])
        assert len(t_res) == len(t_ref) and np.array_equal(v_res, v_ref), (sig, t_res, t_ref)
        assert np.max(np.abs(t_res - t_ref), initial=0) < 1e-4, (sig, t_res - t_ref)


def test_locked_clutch_transmits_torque_without_slip():
    """While stuck, the relative speed stays at its value at locking (a_rel = 0) and the
    transmitted torque (sa) stays within the break-away torque peak*mu0*cgeo*fn."""
    from pshev_dsl import api

    res = api.load("Examples.Friction").simulate(interval=5e-4, progress=False)
    stuck = res["clutch.mode"] == 0
    assert stuck.sum() > 100
    assert np.max(np.abs(res["clutch.w_rel"][stuck])) < 1e-6
    assert np.all(np.abs(res["clutch.tau"][stuck]) <= res["clutch.tau0_max"][stuck] + 1e-9)
    assert np.all(res["clutch.locked"][stuck] == 1)
