"""BrakePressure's table look-up (Modelica.Math.Vectors.interpolate, no longer the pshev-only
`interpolate` built-in: tests/test_bundled_models_are_modelica.py checks every bundled model)
gives the values of an independent linear interpolation (numpy.interp) of its profile."""
from __future__ import annotations

import numpy as np

from helpers import PROJECT_ROOT

def test_brake_pressure_matches_numpy_interp():
    from pshev_dsl import api

    src = PROJECT_ROOT / "tests" / "models" / "pshev_brake.pshev"
    res = api.load(str(src), model="BrakeRelease").simulate(
        stop=1.0, interval=0.001, progress=False)
    profile = np.array([[0, 1], [0.02, 0.75], [0.04, 0.5], [0.06, 0.34], [0.10, 0.2],
                        [0.15, 0.11], [0.20, 0.05], [0.25, 0.015], [0.30, 0]])
    want = 1.6e6 * np.interp(res["time"] - 0.2, profile[:, 0], profile[:, 1])
    assert np.max(np.abs(res["pressure.y"] - want)) < 1e-6 * 1.6e6
