"""`pshev mt --param` reaches every run: each scenario parameter changes the result, and the
changed result is the one the parameter means (checked against the plant's own signals)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from compiler.mt import cases as C
from compiler.mt import study


@pytest.fixture(scope="module")
def compiled():
    from pshev_dsl import api

    return api.load(C.MODEL).compiled()


def _run(compiled, **over):
    spec = study.RunSpec(C.NOMINAL, 2, 7.0, tuple((k, float(v)) for k, v in over.items()))
    return study.run_one(compiled, spec, stop=4.4)


@pytest.fixture(scope="module")
def base(compiled):
    return _run(compiled)


def test_cruise_speed_reaches_the_plant_and_the_result(compiled, base):
    for v in (20, 50):
        r = _run(compiled, v_kmh=v)
        speed = r.result["plant.v"]
        assert speed[0] == pytest.approx(v / 3.6, rel=1e-9)
        assert np.max(np.abs(speed - v / 3.6)) < 0.3  # the driver's torque holds the cruise
        assert r.metrics.jerk_max != pytest.approx(base.metrics.jerk_max, rel=1e-6)


def test_mt_request_time_moves_the_stages(compiled):
    r = _run(compiled, t_MT=3.7)
    st, t = r.result["dccs.sup.stage"], r.result.time
    assert t[np.argmax(st >= 2)] == pytest.approx(3.7, abs=1.5e-3)
    assert r.metrics.t_from == pytest.approx(3.7)


@pytest.mark.parametrize("name, value", [("j_set", 3.0), ("persons", 4.0), ("slope", 0.05),
                                         ("noise_seed", 7.0), ("noise", 0.0)])
def test_each_parameter_changes_the_result(compiled, base, name, value):
    r = _run(compiled, **{name: value})
    assert r.metrics.jerk_max != pytest.approx(base.metrics.jerk_max, rel=1e-6), name


def test_noise_zero_makes_the_sensors_exact(compiled):
    r = _run(compiled, noise=0.0)
    res = r.result
    # the resolver reading is the plant angle of a sample (this one or, for an output point
    # recorded just before the sample, the previous one): no quantisation, no noise
    y, phi = res["resolverMG2.y"], res["plant.phi_MG2"]
    err = np.minimum(np.abs(y[1:] - phi[1:]), np.abs(y[1:] - phi[:-1]))
    assert np.max(err) < 1e-9 * np.max(np.abs(phi))
    assert res["torqueMG2.y"][0] == pytest.approx(res["plant.tau_MG2"][0], rel=1e-9)


def test_slope_and_persons_reach_the_vehicle(compiled, base):
    """MG2 starts with the torque that carries the road load of that mass on that grade."""
    r = _run(compiled, persons=2.0, slope=0.03)

    def load(m, slope):
        b = math.atan(slope)
        return 0.31 * m * 9.81 * (0.012 * math.cos(b) + math.sin(b)) / 4.044 / 2.342

    expected = base.result["plant.tau_MG2"][0] + load(1538 + 150, 0.03) - load(1538, 0.0)
    assert r.result["plant.tau_MG2"][0] == pytest.approx(expected, rel=1e-9)
