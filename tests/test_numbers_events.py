"""Events that once gave a silent wrong answer (issue 12, "Numbers"), against analytic
references: a reinit in a when-clause that changes its own condition, Zeno accumulation, a
relation true only inside one integrator step."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import model_path
from pshev_dsl import api

MODELS = model_path("numbers.pshev")
ALL_METHODS = ["DOPRI5", "RK45", "LSODA", "Radau", "BDF"]


def simulate(name, **options):
    return api.load(MODELS, model=f"Numbers.{name}").simulate(progress=False, **options)


def sawtooth(t):
    """V of Numbers.Sawtooth: V = t - T_k after the k-th reset, T_k = 0.25 k (k + 1) / 2."""
    k = np.floor((np.sqrt(1 + 32 * np.asarray(t)) - 1) / 2)  # resets by time t
    return t - 0.125 * k * (k + 1)


@pytest.mark.parametrize("method", ALL_METHODS)
def test_a_reinit_in_a_clause_that_changes_its_own_condition_is_applied(method):
    res = simulate("Sawtooth", stop=4.0, interval=0.01, method=method, tolerance=1e-8)
    resets = 0.125 * np.arange(1, 6) * np.arange(2, 7)  # 0.25, 0.75, 1.5, 2.5, 3.75
    away = np.min(np.abs(res.time[:, None] - resets[None, :]), axis=1) > 1e-6
    err = np.abs(res["V"] - sawtooth(res.time))[away]
    assert err.max() < 1e-6, err.max()
    assert res["Vmax"][-1] == pytest.approx(0.25 * 6)
    assert res.stats.state_events == 5
