"""Method auto on a stiff model: it switches to an implicit method, and its answer is within
about ten times the tolerance of a tight scipy Radau reference (before: Robertson's y1 off by
5e-4 at tolerance 1e-6, with a note only)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import model_path
from pshev_dsl import api

TOL = 1e-6


def robertson(t, y):
    return [-0.04 * y[0] + 1e4 * y[1] * y[2],
            0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2,
            3e7 * y[1] ** 2]


@pytest.fixture(scope="module")
def reference():
    times = np.linspace(0, 40, 501)
    ref = solve_ivp(robertson, (0, 40), [1, 0, 0], method="Radau", rtol=1e-12,
                    atol=[1e-14, 1e-18, 1e-14], t_eval=times)
    assert ref.success
    return ref


@pytest.mark.parametrize("method", [None, "LSODA", "Radau", "BDF"])
def test_robertson_is_within_ten_times_the_tolerance(method, reference):
    m = api.load(model_path("numbers.pshev"), model="Numbers.Robertson")
    res = m.simulate(method=method, tolerance=TOL, progress=False)
    np.testing.assert_array_equal(res.time, reference.t)
    for i, name in enumerate(["y1", "y2", "y3"]):  # absolute: atol = TOL (nominal 1)
        err = np.max(np.abs(res[name] - reference.y[i]))
        assert err < 10 * TOL, (name, err)
    if method is None:
        assert res.stats.method != "DOPRI5"
        assert any("switched" in n for n in res.stats.notes), res.stats.notes
    # without state relations the implicit methods keep their long steps (no bound by the
    # output interval: 500 points, far fewer steps)
    assert res.stats.steps < 250, res.stats.steps
