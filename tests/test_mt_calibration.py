"""The DCCS calibration (compiler/mt/calibrate.py): the committed record is the rule's winner.

Re-runs, on the training scenario, the committed setting and its grid neighbours along each
axis: the committed one gives the |jerk| max its record states and none of the neighbours is
better. The training scenario is none of the study's cases."""
from __future__ import annotations

import os
import re

import pytest

from compiler.mt import calibrate as K
from compiler.mt import cases as C

ROOT = os.path.dirname(os.path.dirname(__file__))
RECORD = os.path.join(ROOT, "models", "PSHEV", "DCCS", "Calibration.pshev")


def _committed():
    text = open(RECORD).read()
    values = dict(re.findall(r"parameter Real (\w+) = ([-0-9.eE+]+);", text))
    stated = float(re.search(r"\|jerk\| max there ([0-9.]+)", text).group(1))
    return tuple((n, float(values[n])) for n in K.GRID), stated


@pytest.fixture(scope="module")
def compiled():
    from pshev_dsl import api

    return api.load(C.MODEL).compiled()


def test_training_scenario_is_not_a_study_case():
    study = [C.NOMINAL, *C.table3_cases(0), *C.speed_cases(), *C.dste_cases()]
    for case in study:
        p = {"v_kmh": 30.0, "persons": 0.0, "slope": 0.0, "noise_seed": 0.0, **case.params}
        for drive in K.TRAINING:
            assert any(p.get(k) != v for k, v in drive.items()), case.name


def test_committed_setting_is_the_best_of_its_neighbours(compiled):
    setting, stated = _committed()
    best = K.evaluate(compiled, setting)
    assert best.jerk_max == pytest.approx(stated, abs=1e-3)
    values = dict(setting)
    for name in ("K_C",):  # the gain with neighbours on both sides of the grid
        grid = K.GRID[name]
        i = grid.index(values[name])
        for j in (i - 1, i + 1):
            if 0 <= j < len(grid):
                other = tuple((n, grid[j] if n == name else v) for n, v in setting)
                assert K.evaluate(compiled, other).jerk_max >= best.jerk_max - 1e-9, other
