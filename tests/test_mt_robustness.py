"""The Table 3 robustness cases (Table 5's values; compiler/mt/cases.py): 9 runs, about 40 s."""
from __future__ import annotations

import pytest

from compiler.mt import cases as C
from compiler.mt import study
from compiler.mt.metrics import improvement

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def runs():
    from pshev_dsl import api

    compiled = api.load(C.MODEL).compiled()
    specs = study.default_specs(["case1", "case2", "case3"], [1, 2, 3], 7.0, seed=0)
    out = {}
    for r in study.run_all(compiled, specs, progress=False):
        out.setdefault(r.spec.case.name, {})[C.STRATEGIES[r.spec.strategy]] = r.metrics.jerk_max
    return out


@pytest.mark.parametrize("case", ["case1", "case2", "case3"])
def test_ordering_and_targets_in_each_table3_case(runs, case):
    j = runs[case]
    assert j["BC"] > j["TCRL"] > j["TCRL-ADFC"]
    # realistic sensors (docs/mt.md, section 7): TCRL 45-46 % better than BC, TCRL-ADFC
    # 49-51 %; the paper's 79.63 / 91.83 % and the 7.7 m/s^3 target are not met
    assert improvement(j["BC"], j["TCRL"]) >= 40
    assert improvement(j["BC"], j["TCRL-ADFC"]) >= 45
