"""The 1-D table interpolation built-in, interpolate(x, y, xi) and interpolate(table, xi), as
Modelica.Math.Vectors.interpolate: linear between points, linear extrapolation outside, a
one-point table constant; compared with numpy.interp (and its extrapolated ends)."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import model_path
from pshev_dsl.diagnostics import PshevError


def expected(x):
    xs, ys = np.array([0.0, 1.0, 3.0]), np.array([0.5, 0.3, 0.4])
    y = np.interp(x, xs, ys)
    lo, hi = x < 0, x > 3
    y[lo] = 0.5 + (x[lo] - 0) * (0.3 - 0.5) / 1.0
    y[hi] = 0.3 + (x[hi] - 1) * (0.4 - 0.3) / 2.0
    return y


def test_interpolate_matches_linear_interpolation_and_extrapolation():
    from pshev_dsl import api

    res = api.load(model_path("interpolate.pshev"), model="Table").simulate(
        interval=0.01, tolerance=1e-10, progress=False)
    x = res["x"]
    assert np.max(np.abs(res["y"] - expected(x))) < 1e-12
    assert np.array_equal(res["y"], res["y_table"])
    assert np.all(res["y_one"] == 0.5)
    # the curve is continuous, so its integral is smooth: compare with the exact one
    fine = np.linspace(-1, 4, 500001)
    area = np.sum((expected(fine)[1:] + expected(fine)[:-1]) / 2 * np.diff(fine))
    assert res["dy"][-1] == pytest.approx(area, rel=1e-7)


def test_interpolate_rejects_decreasing_x():
    from pshev_dsl import api

    with pytest.raises(PshevError) as info:
        api.load(model_path("interpolate.pshev"), model="Decreasing").dae()
    assert "strictly increasing" in str(info.value)
