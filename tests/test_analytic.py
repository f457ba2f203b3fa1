"""Physics tests of the compiler core: simulated trajectories against analytic or scipy solutions.

Each model lives in tests/models (or examples/); each test states its tolerance. The
integrations run at 1e-9..1e-10, so a correct model is off by ~1e-8 of the signal scale; the
tolerances (1e-6..1e-5 of the scale) leave room for that and still fail any wrong sign, ratio
or missing term by orders of magnitude.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import PROJECT_ROOT, model_path


def simulate(path, model, **options):
    """Load `model` from `path` through the public API and simulate it."""
    from pshev_dsl import api

    return api.load(str(path), model=model).simulate(**options)


def assert_close(actual, expected, atol, what):
    """max |actual - expected| <= atol, with the worst error in the message."""
    err = float(np.max(np.abs(np.asarray(actual) - np.asarray(expected))))
    assert err <= atol, f"{what}: max error {err:.3e} > {atol:.1e}"


# ---------------------------------------------------------------- damped mass-spring
def damped_oscillator(t, J, k, d, phi0):
    """phi, w, a of J*phi'' + d*phi' + k*phi = 0 with phi(0) = phi0, w(0) = 0 (underdamped)."""
    omega0 = np.sqrt(k / J)
    sigma = d / (2 * J)
    omega_d = np.sqrt(omega0**2 - sigma**2)
    decay = np.exp(-sigma * t)
    phi = phi0 * decay * (np.cos(omega_d * t) + sigma / omega_d * np.sin(omega_d * t))
    w = -phi0 * omega0**2 / omega_d * decay * np.sin(omega_d * t)
    a = -(k * phi + d * w) / J
    return phi, w, a


@pytest.mark.parametrize("params, k", [({}, 8.0), ({"k": 2.0}, 2.0)])
def test_damped_mass_spring_matches_analytic_solution(params, k):
    J, d, phi0 = 0.5, 0.2, 1.0
    res = simulate(model_path("mass_spring.pshev"), "MassSpring", start=0.0, stop=5.0,
                   interval=1e-2, tolerance=1e-10, method="Radau", params=params)
    phi, w, a = damped_oscillator(res.time, J, k, d, phi0)
    assert res.time[0] == pytest.approx(0.0) and res.time[-1] == pytest.approx(5.0)
    assert_close(res["inertia1.phi"], phi, 1e-6, "inertia1.phi")
    assert_close(res["inertia1.w"], w, 1e-6 * np.sqrt(k / J), "inertia1.w")
    assert_close(res["inertia1.a"], a, 1e-6 * k / J, "inertia1.a")
    assert_close(res["springDamper.phi_rel"], phi, 1e-6, "springDamper.phi_rel")
    assert_close(res["springDamper.tau"], k * phi + d * w, 1e-6 * k, "springDamper.tau")


# ---------------------------------------------------------------- ideal gear, index 3
def test_ideal_gear_between_inertias_matches_integrated_sine():
    J1, J2, ratio, A, f = 0.2, 3.0, 4.0, 3.0, 2.0
    phi2_0, w2_0 = 0.3, 0.5
    res = simulate(model_path("gear.pshev"), "GearedInertias", start=0.0, stop=2.0,
                   interval=1e-2, tolerance=1e-10, method="Radau")
    t = res.time
    omega = 2 * np.pi * f
    J_eq = J1 + J2 / ratio**2  # inertia seen at the driving side
    tau = A * np.sin(omega * t)
    a1 = tau / J_eq
    w2 = w2_0 + A / (J_eq * ratio) * (1 - np.cos(omega * t)) / omega
    phi2 = phi2_0 + w2_0 * t + A / (J_eq * ratio * omega) * (t - np.sin(omega * t) / omega)
    assert_close(res["inertia1.a"], a1, 1e-6, "inertia1.a")
    assert_close(res["inertia2.a"], a1 / ratio, 1e-6, "inertia2.a")
    assert_close(res["inertia2.w"], w2, 1e-7, "inertia2.w")
    assert_close(res["inertia1.w"], ratio * w2, 1e-6, "inertia1.w")
    assert_close(res["inertia2.phi"], phi2, 1e-7, "inertia2.phi")
    assert_close(res["inertia1.phi"], ratio * phi2, 1e-6, "inertia1.phi")
    # torque through the gear: inertia2 is accelerated by -idealGear.flange_b.tau only
    assert_close(res["idealGear.flange_b.tau"], -J2 * a1 / ratio, 1e-6, "idealGear.flange_b.tau")


# ---------------------------------------------------------------- Cartesian pendulum, index 3
def test_cartesian_pendulum_keeps_its_length_and_matches_angle_ode():
    L, m, g, theta0 = 1.2, 0.8, 9.81, 0.6
    res = simulate(model_path("pendulum.pshev"), "CartesianPendulum", start=0.0, stop=3.0,
                   interval=1e-2, tolerance=1e-10, method="Radau")
    x, y = res["x"], res["y"]
    assert_close(x**2 + y**2, L**2, 1e-6, "constraint x^2 + y^2 - L^2")

    def angle_ode(t, s):
        return [s[1], -g / L * np.sin(s[0])]

    ref = solve_ivp(angle_ode, (0.0, 3.0), [theta0, 0.0], t_eval=res.time, method="DOP853",
                    rtol=1e-10, atol=1e-12)
    theta, dtheta = ref.y
    assert_close(x, L * np.sin(theta), 1e-6, "x")
    assert_close(y, -L * np.cos(theta), 1e-6, "y")
    assert_close(res["vx"], L * np.cos(theta) * dtheta, 1e-5, "vx")
    assert_close(res["vy"], L * np.sin(theta) * dtheta, 1e-5, "vy")
    tension = m * g * np.cos(theta) + m * L * dtheta**2
    assert_close(res["lambda"], tension / L, 1e-5, "lambda")


# ---------------------------------------------------------------- Ravigneaux 4-node lever
LEVER = dict(i1=-3.179, i2=2.342, J_S1=0.05, J_S2=0.07, J_C=0.02, J_R=0.05, J_E=0.2, J_L=4.0,
             c_e=618.0, d_e=10.0, c_s=2864.0, d_s=15.0, T_MG1=19.3, T_load=-80.0)


def lever_reference(t_eval, s0=(0.0, 0.0, 0.01, -0.02, 30.0, 20.0, 19.0, 30.5)):
    """The lever drivetrain as a 4-DOF ODE in q = (phi_R, phi_C, phi_E, phi_L), from
    s0 = (q, dq/dt) at t_eval[0].

    Node angles (S1, S2, C, R, E, L) = K q with the Willis rows for the suns; the mass matrix is
    K^T diag(J) K and the generalized forces K^T T_nodes (node torques acting on each node).
    """
    p = LEVER
    i1, i2 = p["i1"], p["i2"]
    K = np.array([[i1, 1 - i1, 0, 0], [i2, 1 - i2, 0, 0], [0, 1, 0, 0], [1, 0, 0, 0],
                  [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    J = np.diag([p["J_S1"], p["J_S2"], p["J_C"], p["J_R"], p["J_E"], p["J_L"]])
    M_inv = np.linalg.inv(K.T @ J @ K)

    def rhs(t, s):
        (phR, phC, phE, phL), (wR, wC, wE, wL) = s[:4], s[4:]
        tau_e = p["c_e"] * (phC - phE) + p["d_e"] * (wC - wE)  # damperTDS: engine -> carrier
        tau_s = p["c_s"] * (phL - phR) + p["d_s"] * (wL - wR)  # shaft: ring -> load
        T_MG2 = 60 + 20 * np.sin(2 * np.pi * 4 * t)
        T_nodes = np.array([p["T_MG1"], T_MG2, -tau_e, tau_s, tau_e, -tau_s + p["T_load"]])
        return np.concatenate([s[4:], M_inv @ (K.T @ T_nodes)])

    sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), list(s0), t_eval=t_eval, method="DOP853",
                    rtol=1e-11, atol=1e-11)
    w = K @ sol.y[4:]
    return dict(zip(["mg1.w", "mg2.w", "carrierInertia.w", "ringInertia.w", "engine.w", "load.w"], w),
                **{"ringInertia.phi": sol.y[0], "carrierInertia.phi": sol.y[1]})


@pytest.fixture(scope="module")
def lever_result():
    return simulate(model_path("ravigneaux.pshev"), "LeverDrivetrain", start=0.0, stop=1.5,
                    interval=5e-3, tolerance=1e-10, method="Radau")


def test_ravigneaux_lever_drivetrain_matches_reduced_lever_ode(lever_result):
    res = lever_result
    ref = lever_reference(res.time)
    for name, expected in ref.items():
        scale = max(1.0, float(np.max(np.abs(expected))))
        assert_close(res[name], expected, 1e-6 * scale, name)


def test_ravigneaux_lever_kinematics_and_power_balance_hold_along_trajectory(lever_result):
    res = lever_result
    i1, i2 = LEVER["i1"], LEVER["i2"]
    wR, wC = res["ringInertia.w"], res["carrierInertia.w"]
    scale = float(np.max(np.abs(res["mg1.w"])))
    assert_close(res["mg1.w"], i1 * wR + (1 - i1) * wC, 1e-9 * scale, "sun1 Willis relation")
    assert_close(res["mg2.w"], i2 * wR + (1 - i2) * wC, 1e-9 * scale, "sun2 Willis relation")
    terms = [res["lever.sun1.tau"] * res["mg1.w"], res["lever.sun2.tau"] * res["mg2.w"],
             res["lever.carrier.tau"] * wC, res["lever.ring.tau"] * wR]
    power_scale = float(np.max(np.sum(np.abs(terms), axis=0)))
    assert_close(np.sum(terms, axis=0), 0.0, 1e-9 * power_scale, "lever power balance")


# ---------------------------------------------------------------- electrical RC network
def test_parallel_capacitors_decay_with_summed_capacitance():
    R, C1, C2, V0 = 100.0, 2e-3, 3e-3, 12.0
    res = simulate(model_path("rc_parallel.pshev"), "ParallelCapacitors", start=0.0, stop=2.0,
                   interval=1e-2, tolerance=1e-10, method="Radau")
    tau = R * (C1 + C2)
    v = V0 * np.exp(-res.time / tau)
    assert_close(res["capacitor1.v"], v, 1e-6 * V0, "capacitor1.v")
    assert_close(res["capacitor2.v"], v, 1e-6 * V0, "capacitor2.v")
    assert_close(res["resistor.i"], v / R, 1e-6 * V0 / R, "resistor.i")
    assert_close(res["capacitor1.i"], -C1 / tau * v, 1e-6 * V0 / R, "capacitor1.i")
    assert_close(res["capacitor2.i"], -C2 / tau * v, 1e-6 * V0 / R, "capacitor2.i")
    assert_close(res["ground.p.i"], 0.0, 1e-9, "ground.p.i (currents sum to zero at ground)")


# ---------------------------------------------------------------- chain of inertias (arrays, for)
def chain_reference(t_eval, n=6, J=0.1, c=400.0, d=0.3):
    """phi, w of the spring-damper chain housing - 1 - 2 - ... - n, torque at inertia n."""

    def rhs(t, s):
        phi, w = s[:n], s[n:]
        rel_phi = np.diff(np.concatenate([[0.0], phi]))
        rel_w = np.diff(np.concatenate([[0.0], w]))
        tau = c * rel_phi + d * rel_w  # springDamper[i].tau
        torque = -tau + np.concatenate([tau[1:], [0.0]])
        torque[-1] += 0.5 + 2 * np.sin(2 * np.pi * 3 * t)
        return np.concatenate([w, torque / J])

    sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), np.zeros(2 * n), t_eval=t_eval,
                    method="DOP853", rtol=1e-11, atol=1e-13)
    return sol.y[:n], sol.y[n:]


def test_inertia_chain_from_component_arrays_matches_scipy():
    n = 6
    res = simulate(model_path("chain.pshev"), "InertiaChain", start=0.0, stop=2.0,
                   interval=1e-2, tolerance=1e-10, method="Radau")
    phi, w = chain_reference(res.time, n=n)
    for i in range(n):
        name = f"inertia[{i + 1}]"
        assert_close(res[f"{name}.phi"], phi[i], 1e-6 * np.max(np.abs(phi[i])), f"{name}.phi")
        assert_close(res[f"{name}.w"], w[i], 1e-6 * np.max(np.abs(w[i])), f"{name}.w")
    assert_close(res["springDamper[1].phi_rel"], phi[0], 1e-6 * np.max(np.abs(phi[0])),
                 "springDamper[1].phi_rel")
    assert_close(res[f"springDamper[{n}].phi_rel"], phi[n - 1] - phi[n - 2],
                 1e-6 * np.max(np.abs(phi[0])), f"springDamper[{n}].phi_rel")


# ---------------------------------------------------------------- the newcomer's example
def test_example_first_matches_scipy():
    Jm, Jl, c, d, d_bearing, T0 = 0.05, 0.5, 500.0, 2.0, 0.5, 10.0
    res = simulate(PROJECT_ROOT / "examples" / "first.pshev", "DrivenInertia", start=0.0, stop=2.0,
                   interval=1e-2, tolerance=1e-10, method="Radau")

    def rhs(t, s):
        phm, phl, wm, wl = s
        tau = c * (phl - phm) + d * (wl - wm)
        return [wm, wl, (T0 + tau) / Jm, (-tau - d_bearing * wl) / Jl]

    ref = solve_ivp(rhs, (0.0, 2.0), [0.0, 0.0, 0.0, 0.0], t_eval=res.time, method="DOP853",
                    rtol=1e-11, atol=1e-12)
    assert_close(res["motor.w"], ref.y[2], 1e-6 * 20, "motor.w")
    assert_close(res["load.w"], ref.y[3], 1e-6 * 20, "load.w")
    assert_close(res["shaft.phi_rel"], ref.y[1] - ref.y[0], 1e-8, "shaft.phi_rel")


# ---------------------------------------------------------------- more library components
def test_planetary_with_sensors_has_constant_accelerations():
    ratio, T, J_sun, J_carrier = 100 / 40, 2.0, 0.01, 0.5
    res = simulate(model_path("library_parts.pshev"), "PlanetaryWithSensors", start=0.0, stop=1.0,
                   interval=1e-2, tolerance=1e-10, method="Radau")
    t = res.time
    # ring held: w_sun = (1 + ratio)*w_carrier; the sun drives the carrier with (1 + ratio)*tau_sun
    a_c = T / (J_sun * (1 + ratio) + J_carrier / (1 + ratio))
    assert_close(res["carrier.w"], a_c * t, 1e-7 * a_c, "carrier.w")
    assert_close(res["sun.w"], (1 + ratio) * a_c * t, 1e-7 * a_c * (1 + ratio), "sun.w")
    assert_close(res["speedSensor.w"], a_c * t, 1e-7 * a_c, "speedSensor.w")
    assert_close(res["accSensor.a"], np.full_like(t, a_c), 1e-7 * a_c, "accSensor.a")
    assert_close(res["angleSensor.phi"], a_c * t**2 / 2, 1e-7 * a_c, "angleSensor.phi")
    assert_close(res["relSpeedSensor.w_rel"], -ratio * a_c * t, 1e-7 * a_c * ratio,
                 "relSpeedSensor.w_rel")
    assert_close(res["torqueSensor.tau"], np.full_like(t, J_carrier * a_c / (1 + ratio)), 1e-7 * T,
                 "torqueSensor.tau")
    assert_close(res["planetary.ring.tau"], ratio * res["torqueSensor.tau"], 1e-7 * T,
                 "planetary.ring.tau")


def test_speed_source_follows_its_reference_through_the_filter():
    w_ref, w_crit, J = 10.0, 2 * np.pi * 5, 0.3
    res = simulate(model_path("library_parts.pshev"), "SpeedFollower", start=0.0, stop=0.5,
                   interval=1e-3, tolerance=1e-10, method="Radau")
    w = w_ref * (1 - np.exp(-w_crit * res.time))
    assert_close(res["inertia.w"], w, 1e-6 * w_ref, "inertia.w")
    assert_close(res["speed.a"], w_ref * w_crit * np.exp(-w_crit * res.time), 1e-6 * w_ref * w_crit,
                 "speed.a")
    assert_close(res["speed.flange.tau"], -J * w_ref * w_crit * np.exp(-w_crit * res.time),
                 1e-6 * J * w_ref * w_crit, "speed.flange.tau")


def test_signal_math_blocks_compute_the_torque():
    res = simulate(model_path("library_parts.pshev"), "SignalMath", start=0.0, stop=1.0,
                   interval=1e-2, tolerance=1e-10, method="Radau")
    expected = {"gain.y": -6.0, "add.y": 4.0, "product.y": 1.5, "division.y": 6.0,
                "add3.y": -1.25, "feedback.y": -7.25}
    for name, value in expected.items():
        assert_close(res[name], value, 1e-12, name)
    t = res.time
    assert_close(res["inertia.w"], 1 - 7.25 / 2 * t, 1e-8, "inertia.w")
    assert_close(res["inertia.phi"], t - 7.25 / 4 * t**2, 1e-8, "inertia.phi")


def test_rl_circuit_current_rises_exponentially():
    V, R, L, G = 10.0, 5.0, 0.5, 1e-2
    res = simulate(model_path("library_parts.pshev"), "RLCircuit", start=0.0, stop=0.5,
                   interval=1e-3, tolerance=1e-10, method="Radau")
    i = V / R * (1 - np.exp(-R / L * res.time))
    assert_close(res["inductor.i"], i, 1e-6 * V / R, "inductor.i")
    assert_close(res["inductor.v"], V * np.exp(-R / L * res.time), 1e-6 * V, "inductor.v")
    assert_close(res["source.i"], -(i + G * V), 1e-6 * V / R, "source.i (current into p)")
    assert_close(res["leak.i"], np.full_like(res.time, G * V), 1e-9, "leak.i")


def test_si_types_carry_their_units_into_the_dae():
    from pshev_dsl import api

    dae = api.load(model_path("mass_spring.pshev"), model="MassSpring").dae()
    units = {"inertia1.phi": "rad", "inertia1.w": "rad/s", "inertia1.a": "rad/s2",
             "springDamper.tau": "N.m", "J": "kg.m2", "k": "N.m/rad", "d": "N.m.s/rad"}
    found = {name: dae.var(name).unit for name in units}
    assert found == units
