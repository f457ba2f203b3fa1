"""The Table 3 robustness cases (Table 5's values; compiler/mt/cases.py): 9 runs, a few seconds
with the events in C."""
from __future__ import annotations

import pytest

from compiler.mt import cases as C
from compiler.mt import study
from compiler.mt.metrics import improvement

@pytest.fixture(scope="module")
def runs():
    from pshev_dsl import api

    compiled = api.load(C.MODEL).compiled()
    specs = study.default_specs(["case1", "case2", "case3"], [1, 2, 3], 7.0, seed=0)
    out = {}
    for r in study.run_all(compiled, specs, progress=False):
        out.setdefault(r.spec.case.name, {})[C.STRATEGIES[r.spec.strategy]] = r.metrics
    return out


@pytest.mark.parametrize("case", ["case1", "case2", "case3"])
def test_ordering_by_the_felt_jerk_and_the_improvements_in_each_table3_case(runs, case):
    j = {s: m.jerk_max for s, m in runs[case].items()}
    felt = {s: m.jerk_felt for s, m in runs[case].items()}
    arms = {s: m.arms_max for s, m in runs[case].items()}
    assert felt["BC"] > felt["TCRL"] > felt["TCRL-ADFC"]
    assert arms["BC"] > arms["TCRL-ADFC"] and arms["TCRL"] > arms["TCRL-ADFC"]
    # realistic sensors (docs/mt.md, section 0): TCRL 45-52 % better than BC, TCRL-ADFC
    # 51-57 %; the paper's 79.63 / 91.83 % and the 7.7 m/s^3 target are not met
    assert improvement(j["BC"], j["TCRL"]) >= 40
    assert improvement(j["BC"], j["TCRL-ADFC"]) >= 48


@pytest.mark.parametrize("case", [
    pytest.param("case1", marks=pytest.mark.xfail(
        strict=True, raises=AssertionError,
        reason="case 1 (5.7 % grade, C_TI and estimates off): TCRL 41.9 against TCRL-ADFC 42.6 "
               "m/s^3 at the first firing (4.278 s), where the damper-torque estimate lags "
               "the combustion's first pulse (docs/mt.md, section 0)")),
    "case2", "case3"])
def test_ordering_by_the_raw_jerk_in_each_table3_case(runs, case):
    j = {s: m.jerk_max for s, m in runs[case].items()}
    assert j["BC"] > j["TCRL"] > j["TCRL-ADFC"]
