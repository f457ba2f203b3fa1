"""PSHEV.BrakeB1 (seed eq 9) on the MSL friction state machine: break-away while the pressure is
released, sliding with the exponential friction curve, and lock-up when the pressure is applied,
against independent scipy integrations of the same equations."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import model_path

MU_ST, MU_SL, G_B, CGEO, A_B, J = 0.13, 0.10, 0.003, 0.075 * 4, 8e-3, 0.2
PEAK = 1.02  # static capacity / sliding torque at zero slip
RELEASE = np.array([[-1e3, 1], [0, 1], [0.02, 0.75], [0.04, 0.5], [0.06, 0.34], [0.10, 0.2],
                    [0.15, 0.11], [0.20, 0.05], [0.25, 0.015], [0.30, 0], [1e3, 0]])
APPLY = np.array([[-1e3, 0], [0, 0], [0.05, 1], [1e3, 1]])


def mu(w):
    return MU_SL + (MU_ST - MU_SL) * np.exp(-abs(w) * G_B / (MU_ST - MU_SL))


def pressure(t, p_on, t_release, profile, p_free=100.0):
    """The table pressure; the brake counts it as zero (free) below p_free."""
    p = p_on * np.interp(t - t_release, profile[:, 0], profile[:, 1])
    return np.where(p > p_free, p, 0.0)


def simulate(name, stop):
    from pshev_dsl import api

    return api.load(model_path("pshev_brake.pshev"), model=name).simulate(
        start=0.0, stop=stop, interval=1e-4, tolerance=1e-9)


def test_breakaway_and_sliding_match_eq9():
    T, p_on, t_rel = 50.0, 1.6e6, 0.2
    res = simulate("BrakeRelease", 0.6)
    # break-away when the static capacity peak*mu_st*cgeo*A_B*p falls to the driving torque
    p_break = T / (PEAK * MU_ST * CGEO * A_B)
    grid = np.linspace(t_rel, t_rel + 0.3, 300001)
    t_break = grid[np.argmax(pressure(grid, p_on, t_rel, RELEASE) < p_break)]
    stuck = res.time < t_break - 1e-4
    assert np.all(res["shaft.w"][stuck] == 0.0) and np.all(res["brake.locked"][stuck] == 1)
    assert np.allclose(res["brake.tau"][stuck], T, rtol=1e-9)  # the held torque is the drive's
    moving = np.flatnonzero(res["shaft.w"] > 0)
    t_first = res.time[moving[0]]
    assert t_break - 1e-4 <= t_first <= t_break + 2e-4, (t_first, t_break)
    sliding_phase = (res.time > t_break + 1e-3) & (res["pressure.y"] > 100.0)
    assert np.all(res["brake.mode"][sliding_phase] == 1)  # Forward
    assert np.all(res["brake.mode"][res["pressure.y"] < 100.0] == 2)  # Free (p_free = 100 Pa)

    def sliding(t, y):
        return [(T - mu(y[0]) * CGEO * A_B * pressure(t, p_on, t_rel, RELEASE)) / J]

    after = res.time > t_break + 1e-3
    ref = solve_ivp(sliding, (t_break, 0.6), [0.0], t_eval=res.time[after], rtol=1e-10,
                    atol=1e-12, max_step=1e-3, method="DOP853")
    err = np.max(np.abs(res["shaft.w"][after] - ref.y[0]))
    assert err <= 1e-4 * np.max(ref.y[0]), f"sliding speed: max error {err:.2e}"
    tau_ref = mu(ref.y[0]) * CGEO * A_B * pressure(res.time[after], p_on, t_rel, RELEASE)
    assert np.max(np.abs(res["brake.tau"][after] - tau_ref)) <= 1e-4 * T


def test_engagement_stops_and_then_holds():
    w0, p_on, t_app, T = 50.0, 1.0e6, 0.05, 5.0

    def sliding(t, y):
        return [(T - mu(y[0]) * CGEO * A_B * pressure(t, p_on, t_app, APPLY)) / J]

    def stopped(t, y):
        return y[0]

    stopped.terminal = True
    ref = solve_ivp(sliding, (0, 1.0), [w0], events=stopped, rtol=1e-11, atol=1e-12,
                    max_step=1e-3, method="DOP853")
    t_stop = ref.t_events[0][0]
    res = simulate("BrakeEngage", 0.5)
    assert 0.1 < t_stop < 0.4
    before = res.time < t_stop - 1e-3
    ref_w = solve_ivp(sliding, (0, t_stop), [w0], t_eval=res.time[before], rtol=1e-11,
                      atol=1e-12, max_step=1e-3, method="DOP853").y[0]
    assert np.max(np.abs(res["shaft.w"][before] - ref_w)) <= 1e-5 * w0
    held = res.time > t_stop + 1e-3
    # locked at the located zero crossing of w (to the event tolerance), then a = 0 holds it
    assert np.all(np.abs(res["shaft.w"][held]) <= 1e-8 * w0) and np.all(res["brake.mode"][held] == 0)
    assert np.ptp(res["shaft.w"][held]) == 0.0
    assert np.allclose(res["brake.tau"][held], T, rtol=1e-9)  # holds the drive torque
    t_lock = res.time[np.argmax(res["brake.locked"] == 1)]
    assert abs(t_lock - t_stop) <= 2e-4, (t_lock, t_stop)
