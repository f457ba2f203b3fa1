"""PSHEV.RavigneauxLever with PMSMotor, TorsionalDamper, HalfShaft and Vehicle: lever kinematics
and power balance along a trajectory, and the whole run against an independent numpy ODE."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import model_path

I1, I2, I0 = -3.179, 2.342, 4.044
P = dict(J_S1=0.041, J_S2=0.0723, J_C=0.0039, J_R=0.0017, J_E=0.18, m=1538.0, R_w=0.31,
         J_tire=0.9, n_tire=2.0, f=0.012, C_d=0.30, A=2.2, rho=1.2, g=9.81, c_tds=618.0,
         d_tds=10.0, c_ti=2864.0, d_ti=15.0)
# (tau_max, P_max, pole pairs, psi_m, L_d, L_q, T_i) of mg1 and mg2 in LeverDrive
MOTORS = [(96.0, 50e3, 4, 0.064, 0.2e-3, 0.5e-3, 2e-3), (246.0, 70e3, 4, 0.1025, 0.35e-3, 0.35e-3, 3e-3)]
COMMANDS = [(30.0, 3.0, 10.0, 0.0), (80.0, 2.0, 60.0, 0.5)]  # amplitude, f, offset, phase
V0, WC0 = 8.0, 20.0


@pytest.fixture(scope="module")
def run():
    from pshev_dsl import api

    model = api.load(model_path("pshev_lever.pshev"), model="LeverDrive")
    return model.simulate(start=0.0, stop=2.0, interval=1e-3, tolerance=1e-10)


def motor_torque(k, t, w, i_d, i_q):
    """tau_ref limits, q-current reference and eq (2) of PSHEV.PMSMotor k (0: MG1, 1: MG2)."""
    tau_max, p_max, p, psi, L_d, L_q, T_i = MOTORS[k]
    amp, f, off, ph = COMMANDS[k]
    cmd = off + amp * np.sin(2 * np.pi * f * t + ph)
    lim = min(tau_max, p_max / max(abs(w), 1.0))
    i_q_ref = np.clip(cmd, -lim, lim) / (1.5 * p * psi)
    tau = 1.5 * p * (psi * i_q + (L_d - L_q) * i_d * i_q)
    return tau, (0.0 - i_d) / T_i, (i_q_ref - i_q) / T_i


def reference(t_eval):
    """The drivetrain as an ODE in q = (phi_R, phi_C, phi_E, phi_W) and the motor currents.

    Node angles (S1, S2, C, R, E, W) = K q (Willis rows for the suns); mass matrix K^T J K;
    generalized forces K^T (node torques): motors on the suns, the TDS between E and C, the TI
    shaft between R and i0*phi_W, road load on the wheel.
    """
    K = np.array([[I1, 1 - I1, 0, 0], [I2, 1 - I2, 0, 0], [0, 1, 0, 0], [1, 0, 0, 0],
                  [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    J_W = P["m"] * P["R_w"] ** 2 + P["n_tire"] * P["J_tire"]
    M_inv = np.linalg.inv(K.T @ np.diag([P["J_S1"], P["J_S2"], P["J_C"], P["J_R"], P["J_E"], J_W]) @ K)

    def rhs(t, s):
        q, dq, cur = s[:4], s[4:8], s[8:]
        w = K @ dq
        tau1, did1, diq1 = motor_torque(0, t, w[0], cur[0], cur[1])
        tau2, did2, diq2 = motor_torque(1, t, w[1], cur[2], cur[3])
        phi_R, phi_C, phi_E, phi_W = q
        w_R, w_C, w_E, w_W = dq
        t_tds = P["c_tds"] * (phi_C - phi_E) + P["d_tds"] * (w_C - w_E)
        t_ti = P["c_ti"] * (I0 * phi_W - phi_R) + P["d_ti"] * (I0 * w_W - w_R)
        v = P["R_w"] * w_W
        road = P["R_w"] * (0.5 * P["C_d"] * P["rho"] * P["A"] * v * abs(v)
                           + P["m"] * P["g"] * P["f"] * np.tanh(v / 0.1))
        node = np.array([tau1, tau2, -t_tds, t_ti, t_tds, -I0 * t_ti - road])
        return np.concatenate([dq, M_inv @ (K.T @ node), [did1, diq1, did2, diq2]])

    q0 = [0.0, 0.0, 0.02, -0.01 / I0]
    dq0 = [V0 / P["R_w"] * I0, WC0, WC0, V0 / P["R_w"]]
    sol = solve_ivp(rhs, (0, t_eval[-1]), q0 + dq0 + [0.0] * 4, t_eval=t_eval, method="DOP853",
                    rtol=1e-11, atol=1e-11)
    return sol.y, K


def test_lever_kinematics_hold_along_the_trajectory(run):
    w_R, w_C = run["ring.w"], run["carrier.w"]
    for w_sun, i in [(run["mg1.w"], I1), (run["mg2.w"], I2)]:
        residual = w_sun - (i * w_R + (1 - i) * w_C)
        scale = np.max(np.abs(w_sun)) + np.max(np.abs(w_R)) + np.max(np.abs(w_C))
        assert np.max(np.abs(residual)) <= 1e-9 * scale
    assert np.ptp(w_C) > 10 and np.ptp(run["mg1.w"]) > 50  # the trajectory really moves


def test_lever_conserves_power_along_the_trajectory(run):
    terms = np.array([run["lever.sun1.tau"] * run["mg1.w"], run["lever.sun2.tau"] * run["mg2.w"],
                      run["lever.carrier.tau"] * run["carrier.w"], run["lever.ring.tau"] * run["ring.w"]])
    total = np.abs(terms).sum(axis=0)
    assert np.min(total) > 100.0  # kW-level power flows through the lever
    assert np.max(np.abs(terms.sum(axis=0)) / total) <= 1e-9
    # the torque balance itself: T_R + i1*T_S1 + i2*T_S2 = 0 and T_C + (1-i1)T_S1 + (1-i2)T_S2 = 0
    T1, T2 = run["lever.sun1.tau"], run["lever.sun2.tau"]
    scale = np.max(np.abs(T1)) + np.max(np.abs(T2))
    assert np.max(np.abs(run["lever.ring.tau"] + I1 * T1 + I2 * T2)) <= 1e-9 * scale
    assert np.max(np.abs(run["lever.carrier.tau"] + (1 - I1) * T1 + (1 - I2) * T2)) <= 1e-9 * scale


def test_lever_drive_matches_independent_ode(run):
    y, K = reference(run.time)
    w_nodes = K @ y[4:8]
    checks = [("mg1.w", w_nodes[0]), ("mg2.w", w_nodes[1]), ("carrier.w", w_nodes[2]),
              ("ring.w", w_nodes[3]), ("engine.w", w_nodes[4]), ("vehicle.v", P["R_w"] * y[7]),
              ("mg1.i_q", y[9]), ("mg2.i_q", y[11])]
    for name, ref in checks:
        err = np.max(np.abs(run[name] - ref))
        assert err <= 1e-6 * np.max(np.abs(ref)), f"{name}: max error {err:.3e}"
    t_ti = P["c_ti"] * (I0 * y[3] - y[0]) + P["d_ti"] * (I0 * y[7] - y[4])
    err = np.max(np.abs(run["shaft.tau_TI"] - (-t_ti)))
    assert err <= 1e-6 * np.max(np.abs(t_ti)), f"shaft.tau_TI: max error {err:.3e}"
