"""PSHEV.RippleEngine (seed eq 1) driven at constant crank speed: torque against an independent
numpy evaluation of the same equations, ripple frequency, the trends of seed Figs 3-4, and the
charge latched per cylinder at its spark (an ignition step mid-expansion, a backwards crank)."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import model_path

RPM = np.pi / 30
DEG = np.pi / 180

# The engine's parameter values (models/PSHEV/RippleEngine.pshev, docs/plant.md).
ENGINE = dict(bore=0.0778, stroke=0.0788, l_rod=0.1326, eps_c=10.5, m_rec=0.40, p_amb=1.0e5,
              p_exh=1.05e5, T_man=300.0, R_gas=287.0, A_full=3.5e-3, A_leak=2e-6,
              eta_v_max=0.92, eta_v_min=0.75, w_peak=3600 * RPM, n_c=1.30, n_e=1.36, n_b=1.25,
              kappa=1.3, alpha_evo=130 * DEG, dalpha_evo=90 * DEG, alpha_ivo=340 * DEG,
              dalpha_ivo=40 * DEG, AFR=14.7, LHV=43e6, eta_comb=1.0, f_heat=0.4,
              w_heat=1000 * RPM, alpha_soc=-15 * DEG, dalpha_burn=50 * DEG, a_wiebe=5.0,
              m_wiebe=2.0, tau_f0=2.5, c_p=12.0, w_f=1.0)
FIRING_TDC = np.array([0.0, 540.0, 180.0, 360.0]) * DEG  # cylinders 1..4, order 1-3-4-2


def smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def combustion_pressure_rise(w, throttle, ignition, e=ENGINE):
    """(dp_comb, p_man): pressure rise of a full heat release at V_c, manifold pressure."""
    Ap = np.pi / 4 * e["bore"] ** 2
    Vd = Ap * e["stroke"]
    Vc = Vd / (e["eps_c"] - 1)
    A_th = e["A_leak"] + e["A_full"] * (1 - np.cos(np.clip(throttle, 0, 1) * np.pi / 2))
    eta_v = e["eta_v_max"] - (e["eta_v_max"] - e["eta_v_min"]) * np.maximum(
        1 - abs(w) / e["w_peak"], 0) ** 2
    RT = e["R_gas"] * e["T_man"]
    flow_cyl = eta_v * 4 * Vd / (4 * np.pi * RT) * w  # cylinder intake flow per unit p_man
    flow_throttle = 0.6847 * A_th / np.sqrt(RT)  # choked-capped throttle flow per unit p_amb
    p_man = e["p_amb"] / np.sqrt(1 + (flow_cyl / flow_throttle) ** 2)
    eta_heat = e["eta_comb"] * max(1 - e["f_heat"] * np.sqrt(e["w_heat"] / max(abs(w), 1.0)), 0)
    m_air = eta_v * p_man * Vd / RT
    return (e["kappa"] - 1) * ignition * eta_heat * m_air / e["AFR"] * e["LHV"] / Vc, p_man


def sparked_since(theta, theta_start, e=ENGINE):
    """(4, N) booleans: cylinder i passed a spark in (theta_start, theta], turning forward."""
    spark = FIRING_TDC + e["alpha_soc"]  # crank angles of the sparks, modulo 720 deg
    theta = np.atleast_1d(theta)
    turns = [np.floor((theta - s) / (4 * np.pi)) - np.floor((theta_start - s) / (4 * np.pi))
             for s in spark]
    return np.array(turns) > 0


def reference_cylinders(theta, w, throttle, ignition, charged=None, e=ENGINE):
    """Cylinder pressures (4, N) and T_ERT(theta, w, dw/dt = 0), written independently in numpy.

    charged[i] (0/1, per cylinder, optionally per sample) says whether cylinder i holds the
    charge latched at its last spark; None: all do (steady firing at this ignition)."""
    r, l, Ap = e["stroke"] / 2, e["l_rod"], np.pi / 4 * e["bore"] ** 2
    Vd = Ap * e["stroke"]
    Vc = Vd / (e["eps_c"] - 1)
    Vmax = Vc + Vd
    dp_comb, p_man = combustion_pressure_rise(w, throttle, ignition, e)
    charged = np.ones(4) if charged is None else np.asarray(charged, dtype=float)
    p_tdc = p_man * (Vmax / Vc) ** e["n_c"]
    gas = inertia_cw = xp_sq = 0.0
    pressures = []
    for tdc, q in zip(FIRING_TDC, charged * dp_comb):
        t = theta - tdc
        alpha = np.mod(t + 1.5 * np.pi, 4 * np.pi) - 1.5 * np.pi
        root = np.sqrt(l**2 - (r * np.sin(t)) ** 2)
        x = r * (1 - np.cos(t)) + l - root
        xp = r * np.sin(t) + r**2 * np.sin(t) * np.cos(t) / root
        xpp = (r * np.cos(t) + r**2 * np.cos(2 * t) / root
               + r**4 * np.sin(t) ** 2 * np.cos(t) ** 2 / root**3)
        V = Vc + Ap * x
        x_b = 1 - np.exp(-e["a_wiebe"] * (np.maximum(alpha - e["alpha_soc"], 0)
                                          / e["dalpha_burn"]) ** (e["m_wiebe"] + 1))
        comb = x_b * q * (Vc / V) ** e["n_b"]
        s_ev = smoothstep((alpha - e["alpha_evo"]) / e["dalpha_evo"])
        s_iv = smoothstep((alpha - e["alpha_ivo"]) / e["dalpha_ivo"])
        p = np.select(
            [alpha < -np.pi, alpha < 0, alpha < e["alpha_ivo"]],
            [p_man + 0 * alpha, p_man * (Vmax / V) ** e["n_c"] + comb,
             (1 - s_ev) * (p_tdc * (Vc / V) ** e["n_e"] + comb) + s_ev * e["p_exh"]],
            (1 - s_iv) * e["p_exh"] + s_iv * p_man)
        pressures.append(p)
        gas = gas + (p - e["p_amb"]) * Ap * xp
        inertia_cw = inertia_cw + xp * xpp
        xp_sq = xp_sq + xp**2
    inertia = -e["m_rec"] * inertia_cw * w**2
    friction = -4 * e["tau_f0"] * np.tanh(w / e["w_f"]) - e["c_p"] * xp_sq * w
    return np.array(pressures), gas + inertia + friction


def reference_torque(theta, w, throttle, ignition, charged=None, e=ENGINE):
    """T_ERT(theta, w) at constant speed (see reference_cylinders)."""
    return reference_cylinders(theta, w, throttle, ignition, charged, e)[1]


def run_at_speed(rpm, throttle, ignition, revolutions, samples_per_rev=720):
    """Simulate PSHEV.RippleEngine at a constant crank speed; returns the Result."""
    from pshev_dsl import api

    w0 = rpm * RPM
    period = 2 * np.pi / w0
    model = api.load(model_path("pshev_engine.pshev"), model="EngineAtSpeed")
    return model.simulate(start=0.0, stop=revolutions * period, interval=period / samples_per_rev,
                          tolerance=1e-9, params={"w0": w0, "throttle": throttle,
                                                   "ignition": ignition})


def dominant_frequency(t, y, pad=32):
    """Frequency of the largest FFT peak of y - mean(y), zero-padded and parabola-refined."""
    y = np.asarray(y) - np.mean(y)
    n = len(y) * pad
    spec = np.abs(np.fft.rfft(y * np.hanning(len(y)), n))
    k = int(np.argmax(spec[1:])) + 1
    a, b, c = np.log(spec[k - 1:k + 2])
    shift = 0.5 * (a - c) / (a - 2 * b + c)
    return (k + shift) / (n * (t[1] - t[0]))


@pytest.mark.parametrize("rpm, throttle, ignition", [(400, 0.06, 0.0), (1200, 0.24, 1.0)])
def test_engine_torque_matches_numpy_reference(rpm, throttle, ignition):
    res = run_at_speed(rpm, throttle, ignition, revolutions=2)
    theta = res["engine.theta"]
    # a cylinder fires only after its first spark after the start (theta = 0): cylinder 1 is
    # past its spark at t = 0 and fires first at 705 deg
    expected = reference_torque(theta, rpm * RPM, throttle, ignition, sparked_since(theta, 0.0))
    scale = np.max(np.abs(expected))
    err = np.max(np.abs(res["engine.tau"] - expected))
    assert err <= 1e-9 * scale, f"max |T_ERT - reference| = {err:.3e} (scale {scale:.1f} N.m)"
    assert np.allclose(res["engine.w"], rpm * RPM, rtol=1e-9)


@pytest.mark.parametrize("rpm, throttle, ignition",
                         [(400, 0.06, 0.0), (850, 0.06, 0.0), (1500, 0.24, 1.0)])
def test_dominant_ripple_frequency_is_twice_the_crank_frequency(rpm, throttle, ignition):
    res = run_at_speed(rpm, throttle, ignition, revolutions=12, samples_per_rev=180)
    f_crank = rpm / 60
    f_ripple = dominant_frequency(res.time, res["engine.tau"])
    assert f_ripple == pytest.approx(2 * f_crank, rel=1e-2), \
        f"dominant ripple {f_ripple:.3f} Hz, 2 x crank = {2 * f_crank:.3f} Hz"


def peak_torque(rpm, throttle, ignition):
    res = run_at_speed(rpm, throttle, ignition, revolutions=2)
    return float(np.max(res["engine.tau"])), float(np.min(res["engine.tau"]))


def test_motoring_peaks_fall_with_speed_as_fig3():
    """Throttle 6 %, no combustion: positive peaks at 200-600 rpm above the one at 800 rpm."""
    peaks = {rpm: peak_torque(rpm, 0.06, 0.0)[0] for rpm in (200, 400, 600, 800)}
    for rpm in (200, 400, 600):
        assert peaks[rpm] > 1.2 * peaks[800], peaks
    assert peaks[800] > 0, peaks  # still a positive (expansion) peak at 800 rpm


def test_firing_peaks_grow_with_speed_as_fig4():
    """Throttle 24 %, combustion on: the positive peak grows from 900 to 1200 to 1500 rpm."""
    peaks = [peak_torque(rpm, 0.24, 1.0)[0] for rpm in (900, 1200, 1500)]
    assert peaks[0] < peaks[1] < peaks[2], peaks
    assert peaks[2] > 1.03 * peaks[0], peaks
    # and the engine delivers positive mean torque when firing, negative when motoring
    res = run_at_speed(1200, 0.24, 1.0, revolutions=2)
    assert np.mean(res["engine.tau"][:-1]) > 30.0


IGNITION_STEP = """
model EngineIgnitionStep "The ripple engine at constant speed, ignition 0 -> ign at t_ign"
  parameter SI.AngularVelocity w0 = 1200*Constants.pi/30 "Crank speed";
  parameter Real throttle = 0.24 "Throttle position";
  parameter Real ign = 1 "Ignition after the step";
  parameter SI.Time t_ign = 0.1 "Time of the ignition step";
  PSHEV.RippleEngine engine "Engine under test";
  Rotational.Sources.Speed drive(exact=true, phi(start=0, fixed=true)) "Constant-speed drive";
  Blocks.Sources.Constant speed(k=w0) "Speed command";
  Blocks.Sources.Constant throttleSignal(k=throttle) "Throttle position";
  Blocks.Sources.Step ignitionSignal(offset=0, height=ign, startTime=t_ign) "Ignition step";
equation
  connect(speed.y, drive.w_ref);
  connect(drive.flange, engine.flange);
  connect(throttleSignal.y, engine.throttle);
  connect(ignitionSignal.y, engine.ignition);
end EngineIgnitionStep;
"""
SWITCH_THETA = (720 + 30) * DEG  # second cycle; cylinder 1 at 30 deg of its expansion stroke
SPARK_THETA = FIRING_TDC + ENGINE["alpha_soc"]  # crank angles of the sparks (mod 720 deg)


@pytest.fixture(scope="module")
def ignition_step_runs(tmp_path_factory):
    """The step run (ignition 0 -> 1 at SWITCH_THETA) and the motored run (height 0), 1200 rpm."""
    from pshev_dsl import api

    path = tmp_path_factory.mktemp("engine") / "step.pshev"
    path.write_text(IGNITION_STEP)
    model = api.load(str(path), model="EngineIgnitionStep")
    w0 = 1200 * RPM
    interval = 2 * np.pi / w0 / 720  # 0.5 deg
    t_ign = 1500 * interval  # theta = 750 deg, on the output grid
    runs = {}
    for ign in (1.0, 0.0):
        runs[ign] = model.simulate(start=0.0, stop=3060 * interval, interval=interval,
                                   tolerance=1e-9, params={"w0": w0, "ign": ign, "t_ign": t_ign},
                                   progress=False)
    return w0, t_ign, runs[1.0], runs[0.0]


def test_ignition_switch_mid_expansion_does_not_step_the_torque(ignition_step_runs):
    """Ignition 0 -> 1 while cylinder 1 is at 30 deg of its expansion: its charge was latched
    motored at 705 deg, so the torque goes on as motored until cylinder 3's spark (885 deg)."""
    w0, t_ign, fired, motored = ignition_step_runs
    theta = fired["engine.theta"]
    assert theta[np.searchsorted(fired.time, t_ign)] == pytest.approx(SWITCH_THETA, abs=1e-9)
    # the torque jump the old model had (every cylinder's pressure read the current ignition)
    old_jump = float(reference_torque(SWITCH_THETA, w0, 0.24, 1.0)
                     - reference_torque(SWITCH_THETA, w0, 0.24, 0.0))
    assert old_jump > 250.0, old_jump  # 274 N.m
    before_spark = theta < SPARK_THETA[2] + 4 * np.pi  # cylinder 3, next spark at 885 deg
    scale = np.max(np.abs(motored["engine.tau"]))
    err = np.max(np.abs(fired["engine.tau"] - motored["engine.tau"])[before_spark])
    assert err <= 1e-9 * scale, f"torque differs from the motored run by {err:.3e} N.m"
    motored_ref = reference_torque(theta, w0, 0.24, 0.0)
    after = (theta >= SWITCH_THETA) & before_spark
    assert after.sum() > 100
    err_ref = np.max(np.abs(fired["engine.tau"] - motored_ref)[after])
    assert err_ref <= 1e-9 * scale, f"torque after the switch vs motored numpy: {err_ref:.3e} N.m"


def test_after_the_switch_cylinders_fire_at_their_next_spark(ignition_step_runs):
    """The whole step run against numpy with each cylinder charged from its first spark after the
    switch: the order is 3, 4, 2, 1; cylinder 3's peak pressure rises, cylinder 1's (mid-expansion
    at the switch) does not until its next spark at 1425 deg."""
    w0, t_ign, fired, motored = ignition_step_runs
    theta = fired["engine.theta"]
    charged = sparked_since(theta, SWITCH_THETA)
    p_ref, tau_ref = reference_cylinders(theta, w0, 0.24, 1.0, charged)
    scale = np.max(np.abs(tau_ref))
    err = np.max(np.abs(fired["engine.tau"] - tau_ref))
    assert err <= 1e-8 * scale, f"max |T_ERT - reference| = {err:.3e} (scale {scale:.1f} N.m)"
    first_fire = [theta[np.argmax(fired[f"engine.q[{i}]"] > 0)] / DEG for i in range(1, 5)]
    order = [i + 1 for i in np.argsort(first_fire)]
    assert order == [3, 4, 2, 1], first_fire
    expected = (SPARK_THETA / DEG - SWITCH_THETA / DEG) % 720 + SWITCH_THETA / DEG
    assert np.allclose(first_fire, expected, atol=0.5), (first_fire, expected)  # within a sample
    cycle3 = (theta >= SPARK_THETA[2] + 4 * np.pi) & (theta < SPARK_THETA[2] + 8 * np.pi)
    peak3, peak3_motored = np.max(fired["engine.p[3]"][cycle3]), np.max(motored["engine.p[3]"])
    assert peak3 > 2.0 * peak3_motored, (peak3, peak3_motored)
    assert np.max(np.abs(fired["engine.p[3]"] - p_ref[2])) <= 1e-9 * peak3
    rest1 = (theta >= SWITCH_THETA) & (theta < SPARK_THETA[0] + 8 * np.pi)  # up to 1425 deg
    assert np.max(np.abs(fired["engine.p[1]"] - motored["engine.p[1]"])[rest1]) <= 1e-6  # Pa


def test_latched_charge_is_the_pressure_rise_at_the_spark(ignition_step_runs):
    """Consistency: each latched q[i] equals dp_comb of the numpy evaluation (constant speed, so
    the same for every spark), and q[i] changes only at the sparks."""
    w0, t_ign, fired, _ = ignition_step_runs
    dp_comb, _ = combustion_pressure_rise(w0, 0.24, 1.0)
    theta = fired["engine.theta"]
    for i in range(4):
        q = fired[f"engine.q[{i + 1}]"]
        expected = dp_comb * sparked_since(theta, SWITCH_THETA)[i]
        assert np.allclose(q, expected, rtol=1e-12, atol=0.0), i
    assert dp_comb > 30e5  # a real combustion pressure rise (Pa), not a vacuous check


def test_a_crank_turning_backwards_does_not_fire():
    """Driven backwards at 600 rpm with ignition 1 the engine stays motored: no charge latched."""
    from pshev_dsl import api

    w0 = -600 * RPM
    period = 2 * np.pi / abs(w0)
    model = api.load(model_path("pshev_engine.pshev"), model="EngineAtSpeed")
    res = model.simulate(start=0.0, stop=2 * period, interval=period / 720, tolerance=1e-9,
                         params={"w0": w0, "throttle": 0.24, "ignition": 1.0}, progress=False)
    assert res["engine.theta"][-1] == pytest.approx(-4 * np.pi, rel=1e-9)
    for i in range(1, 5):
        assert np.all(res[f"engine.q[{i}]"] == 0.0), i
    expected = reference_torque(res["engine.theta"], w0, 0.24, 0.0)
    err = np.max(np.abs(res["engine.tau"] - expected))
    assert err <= 1e-9 * np.max(np.abs(expected)), err
