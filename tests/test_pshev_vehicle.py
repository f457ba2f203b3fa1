"""PSHEV.Vehicle (seed eq 10-11): coast-down from 30 m/s against the analytic solution."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import model_path

VEHICLE = dict(m=1538.0, R_w=0.31, J_tire=0.9, n_tire=2.0, f=0.012, C_d=0.30, A=2.2, rho=1.2,
               g=9.81)


def coastdown(t, v0, beta, p=VEHICLE):
    """Speed, acceleration, jerk and distance of m_eq*dv/dt = -(F0 + B*v^2), for v > 0.

    F0 = m*g*(f*cos(beta) + sin(beta)); B = 0.5*C_d*rho*A; m_eq = m + n_tire*J_tire/R_w^2.
    v = sqrt(F0/B)*tan(c - k*t) with c = atan(v0*sqrt(B/F0)), k = sqrt(F0*B)/m_eq.
    """
    m_eq = p["m"] + p["n_tire"] * p["J_tire"] / p["R_w"] ** 2
    F0 = p["m"] * p["g"] * (p["f"] * np.cos(beta) + np.sin(beta))
    B = 0.5 * p["C_d"] * p["rho"] * p["A"]
    c, k = np.arctan(v0 * np.sqrt(B / F0)), np.sqrt(F0 * B) / m_eq
    v = np.sqrt(F0 / B) * np.tan(c - k * t)
    a = -(F0 + B * v**2) / m_eq
    jerk = -2 * B * v * a / m_eq
    s = m_eq / B * np.log(np.cos(c - k * t) / np.cos(c))
    return v, a, jerk, s


@pytest.mark.parametrize("beta", [0.0, 0.01, -0.005])
def test_coastdown_matches_analytic_solution(beta):
    from pshev_dsl import api

    v0 = 30.0
    res = api.load(model_path("pshev_vehicle.pshev"), model="Coastdown").simulate(
        start=0.0, stop=60.0, interval=0.25, tolerance=1e-10, params={"vehicle.beta": beta})
    v, a, jerk, s = coastdown(res.time, v0, beta)
    assert v[-1] > 5.0  # the analytic formula holds while the vehicle rolls forward (v >> v_eps)
    for name, ref, scale in [("vehicle.v", v, v0), ("vehicle.a", a, abs(a[0])),
                             ("vehicle.jerk", jerk, abs(jerk[0]))]:
        err = np.max(np.abs(res[name] - ref))
        assert err <= 1e-6 * scale, f"{name}: max error {err:.3e} > {1e-6 * scale:.1e}"
    err = np.max(np.abs(res["vehicle.phi"] * VEHICLE["R_w"] - s))
    assert err <= 1e-6 * s[-1], f"distance: max error {err:.3e}"
    # the resistances are the model's own outputs: air drag 0.5*C_d*rho*A*v^2 at every point
    drag = 0.5 * VEHICLE["C_d"] * VEHICLE["rho"] * VEHICLE["A"] * v**2
    assert np.max(np.abs(res["vehicle.F_d"] - drag)) <= 1e-6 * drag[0]
