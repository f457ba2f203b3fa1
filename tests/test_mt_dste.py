"""The drive-shaft torque observer in the mode transition (seed Fig 16), and the TCRL fed with
measured third derivatives (the print's knowns), which makes the jerk worse than no TCRL."""
from __future__ import annotations

import numpy as np
import pytest

from compiler.mt import cases as C
from compiler.mt import study
from compiler.mt.metrics import observer_check


@pytest.fixture(scope="module")
def compiled():
    from pshev_dsl import api

    return api.load(C.MODEL).compiled()


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="with the realistic sensors the DSTE's input T_Rg_hat carries "
                   "the noise and lag of the motors' reaction-torque estimates: 54 % and 13 % "
                   "errors with the noise-aware gain; the driveline Kalman filter, 12.5 % and 3.5 % (tests/test_driveline_kf.py; docs/mt.md, section 0)")
@pytest.mark.parametrize("case", C.dste_cases(), ids=lambda c: c.name)
def test_dste_estimate_within_3_percent_of_the_maximum_drive_shaft_torque(compiled, case):
    run = study.run_one(compiled, study.RunSpec(case, 3, 7.0))
    r = run.result
    actual = C_I0 * r["plant.tau_TI"]
    chk = observer_check(r.time, r["dccs.dste.T_S_hat"], actual, C.T_MT)
    assert chk.share < 0.03
    # and the check is not empty: the shaft carries a real torque, which moves during the MT
    assert chk.max_torque > 50 and np.ptp(actual[r.time >= C.T_MT]) > 5
    if case.name == "dste_b":  # 2000 kg on 9 %: the shaft holds the car on the hill
        assert np.mean(actual) > 500


C_I0 = 4.044


def test_tcrl_with_measured_third_derivatives_is_worse_than_no_tcrl(compiled):
    """knowns = 2: the bands follow the motors' own inertia torque rates (positive feedback).
    Once the MT excites the driveline, the TCRL amplifies the jerk beyond BC's."""
    from compiler.runtime import simulate

    def jerk_max(params):
        res = simulate(compiled, start=3.0, stop=4.3, interval=1e-3, method="DOP853",
                       params=params, progress=False)
        return np.max(np.abs(res["plant.jerk"][res.time >= C.T_MT]))

    measured = jerk_max({"strategy": 2, "dccs.tcrlKnowns": 2, "noise": 0})
    assert measured > jerk_max({"strategy": 1, "noise": 0}) > 2 * jerk_max({"strategy": 2, "noise": 0})
