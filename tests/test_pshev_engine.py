"""PSHEV.RippleEngine (seed eq 1) driven at constant crank speed: torque against an independent
numpy evaluation of the same equations, ripple frequency, the trends of seed Figs 3-4, the
charge latched per cylinder at its spark (an ignition step mid-expansion, a backwards crank), and
the gas exchange (manifold filling state, pressure trapped per cylinder at BDC: a throttle step
against the analytic solution of the filling equation)."""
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
              m_wiebe=2.0, tau_f0=2.5, c_p=12.0, w_f=1.0, V_man=2.5e-3, x_lam=1e-3)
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


def manifold_flows(w, throttle, e=ENGINE):
    """(beta, k_w, V_man/(R*T)): throttle flow = beta*p_amb*sqrt(1 - (p_man/p_amb)^2), cylinder
    flow = k_w*p_man, and the manifold capacity, of the filling equation."""
    RT = e["R_gas"] * e["T_man"]
    Vd = np.pi / 4 * e["bore"] ** 2 * e["stroke"]
    A_th = e["A_leak"] + e["A_full"] * (1 - np.cos(np.clip(throttle, 0, 1) * np.pi / 2))
    eta_v = e["eta_v_max"] - (e["eta_v_max"] - e["eta_v_min"]) * np.maximum(
        1 - abs(w) / e["w_peak"], 0) ** 2
    return 0.6847 * A_th / np.sqrt(RT), eta_v * 4 * Vd / (4 * np.pi * RT) * abs(w), e["V_man"] / RT


def manifold_time_constant(w, throttle, e=ENGINE):
    """tau_man of the filling equation linearised about its steady state:
    d(m_th - m_cyl)/dp = -(beta*p/(p_amb*sqrt(1 - (p/p_amb)^2)) + k_w) = -(beta^2/k_w + k_w),
    since beta*p_amb*sqrt(1 - (p/p_amb)^2) = k_w*p there."""
    beta, k_w, cap = manifold_flows(w, throttle, e)
    return cap / (k_w + beta**2 / k_w)


def manifold_step_pressure(t, p_start, w, throttle, e=ENGINE):
    """p_man(t) after a throttle step at t = 0 from p_start, constant speed: the filling equation
    with p = p_amb*sin(u) is du/dt = a - b*tan(u) (a = beta/cap, b = k_w/cap), whose solution is
    t(u) = (a*(u - u0) - b*ln((a*cos(u) - b*sin(u))/(a*cos(u0) - b*sin(u0))))/(a^2 + b^2);
    inverted by bisection on [u0, atan(a/b)) (valid while 1 - (p/p_amb)^2 >= x_lam)."""
    beta, k_w, cap = manifold_flows(w, throttle, e)
    a, b = beta / cap, k_w / cap
    u0, u_end = np.arcsin(p_start / e["p_amb"]), np.arctan(a / b)

    def time_at(u):
        ratio = (a * np.cos(u) - b * np.sin(u)) / (a * np.cos(u0) - b * np.sin(u0))
        return (a * (u - u0) - b * np.log(ratio)) / (a**2 + b**2)

    t = np.asarray(t, dtype=float)
    lo, hi = np.full(t.shape, u0), np.full(t.shape, u_end)
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        later = time_at(mid) > t
        hi, lo = np.where(later, mid, hi), np.where(later, lo, mid)
    return e["p_amb"] * np.sin(np.where(t > 0, 0.5 * (lo + hi), u0)), time_at


def sparked_since(theta, theta_start, e=ENGINE):
    """(4, N) booleans: cylinder i passed a spark in (theta_start, theta], turning forward."""
    spark = FIRING_TDC + e["alpha_soc"]  # crank angles of the sparks, modulo 720 deg
    theta = np.atleast_1d(theta)
    turns = [np.floor((theta - s) / (4 * np.pi)) - np.floor((theta_start - s) / (4 * np.pi))
             for s in spark]
    return np.array(turns) > 0


def reference_cylinders(theta, w, throttle, ignition, charged=None, p_man=None, p_trap=None,
                        e=ENGINE):
    """Cylinder pressures (4, N) and T_ERT(theta, w, dw/dt = 0), written independently in numpy.

    charged[i] (0/1, per cylinder, optionally per sample) says whether cylinder i holds the
    charge latched at its last spark; None: all do (steady firing at this ignition).
    Gas exchange (changed with the manifold filling state): p_man (per sample) is the manifold
    pressure, which intake and the exhaust-to-intake blend follow; p_trap (4, N) the pressure
    each cylinder trapped at its last BDC before compression, which compression, expansion and
    the heat release (q = charged*dp_comb/p_man*p_trap) use. None: the steady state at this
    throttle and speed, where both equal the closed form (the former quasi-steady p_man)."""
    r, l, Ap = e["stroke"] / 2, e["l_rod"], np.pi / 4 * e["bore"] ** 2
    Vd = Ap * e["stroke"]
    Vc = Vd / (e["eps_c"] - 1)
    Vmax = Vc + Vd
    dp_comb, p_steady = combustion_pressure_rise(w, throttle, ignition, e)
    p_man = p_steady if p_man is None else np.asarray(p_man, dtype=float)
    p_trap = [p_man] * 4 if p_trap is None else np.asarray(p_trap, dtype=float)
    charged = np.ones(4) if charged is None else np.asarray(charged, dtype=float)
    gas = inertia_cw = xp_sq = 0.0
    pressures = []
    for tdc, fired, p_bdc in zip(FIRING_TDC, charged, p_trap):
        q = fired * dp_comb / p_steady * p_bdc
        p_tdc = p_bdc * (Vmax / Vc) ** e["n_c"]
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
            [p_man + 0 * alpha, p_bdc * (Vmax / V) ** e["n_c"] + comb,
             (1 - s_ev) * (p_tdc * (Vc / V) ** e["n_e"] + comb) + s_ev * e["p_exh"]],
            (1 - s_iv) * e["p_exh"] + s_iv * p_man)
        pressures.append(p)
        gas = gas + (p - e["p_amb"]) * Ap * xp
        inertia_cw = inertia_cw + xp * xpp
        xp_sq = xp_sq + xp**2
    inertia = -e["m_rec"] * inertia_cw * w**2
    friction = -4 * e["tau_f0"] * np.tanh(w / e["w_f"]) - e["c_p"] * xp_sq * w
    return np.array(pressures), gas + inertia + friction


def reference_torque(theta, w, throttle, ignition, charged=None, p_man=None, p_trap=None,
                     e=ENGINE):
    """T_ERT(theta, w) at constant speed (see reference_cylinders)."""
    return reference_cylinders(theta, w, throttle, ignition, charged, p_man, p_trap, e)[1]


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


# --- gas exchange: manifold filling state and the pressure trapped per cylinder at BDC ---

@pytest.mark.parametrize("rpm, throttle", [(200, 0.06), (800, 0.06), (1200, 0.24)])
def test_manifold_state_stays_at_the_closed_form_at_constant_speed(rpm, throttle):
    """Started at its steady state, the manifold state stays at the former closed form
    p_amb/sqrt(1 + (k_w/beta)^2), and every cylinder trapped that pressure."""
    res = run_at_speed(rpm, throttle, 1.0, revolutions=2)
    _, p_closed = combustion_pressure_rise(rpm * RPM, throttle, 1.0)
    for name in ["engine.p_man", "engine.p_man_ss"] + [f"engine.p_trap[{i}]" for i in range(1, 5)]:
        err = np.max(np.abs(res[name] / p_closed - 1))
        assert err <= 1e-9, f"{name}: relative deviation {err:.2e} from {p_closed:.1f} Pa"


THROTTLE_STEP = """
model EngineThrottleStep "The ripple engine at constant speed, throttle th0 -> th0 + dth at t_th"
  parameter SI.AngularVelocity w0 = 1000*Constants.pi/30 "Crank speed";
  parameter Real th0 = 0.06 "Throttle position before the step";
  parameter Real dth = 0.18 "Throttle step";
  parameter SI.Time t_th = 0.1 "Time of the throttle step";
  parameter Real ign = 1 "Ignition (constant)";
  parameter SI.Angle phi0 = 0 "Initial crank angle";
  PSHEV.RippleEngine engine "Engine under test";
  Rotational.Sources.Speed drive(exact=true, phi(start=phi0, fixed=true)) "Constant-speed drive";
  Blocks.Sources.Constant speed(k=w0) "Speed command";
  Blocks.Sources.Step throttleSignal(offset=th0, height=dth, startTime=t_th) "Throttle step";
  Blocks.Sources.Constant ignitionSignal(k=ign) "Ignition";
equation
  connect(speed.y, drive.w_ref);
  connect(drive.flange, engine.flange);
  connect(throttleSignal.y, engine.throttle);
  connect(ignitionSignal.y, engine.ignition);
end EngineThrottleStep;
"""
STEP_RPM = 1000
STEP_PHI0 = 0.25 * DEG  # off the 0.5 deg output grid, so that no output point is a BDC or a spark
STEP_THETA = 780 * DEG + STEP_PHI0  # cylinder 1 at 60 deg (expansion), 3 at -120 deg (compression)
IVC_THETA = FIRING_TDC - np.pi  # crank angles of the BDCs before compression (mod 720 deg)


@pytest.fixture(scope="module")
def throttle_step_model(tmp_path_factory):
    from pshev_dsl import api

    path = tmp_path_factory.mktemp("engine") / "throttle_step.pshev"
    path.write_text(THROTTLE_STEP)
    return api.load(str(path), model="EngineThrottleStep")


def simulate_throttle_step(model, th0, dth, t_th, stop):
    """A throttle step at constant speed (1000 rpm, ignition 1), output every 0.5 deg, with the
    values before and after each event as extra rows."""
    w0 = STEP_RPM * RPM
    return model.simulate(start=0.0, stop=stop, interval=0.5 * DEG / w0, tolerance=1e-9,
                          params={"w0": w0, "th0": th0, "dth": dth, "t_th": t_th, "ign": 1.0,
                                  "phi0": STEP_PHI0}, progress=False, event_points=True)


@pytest.fixture(scope="module")
def big_step(throttle_step_model):
    """Throttle 6 % -> 24 % at STEP_THETA (as the plant at ignition), 0.25 s after the step."""
    w0 = STEP_RPM * RPM
    t_th = (STEP_THETA - STEP_PHI0) / w0
    return w0, t_th, simulate_throttle_step(throttle_step_model, 0.06, 0.18, t_th, t_th + 0.25)


def single_rows(time):
    """Rows that are not one of the before/after pairs at an event time."""
    pair = np.diff(time) == 0
    keep = np.ones(len(time), dtype=bool)
    keep[1:] &= ~pair
    keep[:-1] &= ~pair
    return keep


def step_manifold(t, t_th, w0, th0=0.06, th1=0.24):
    """Analytic p_man(t) of the step run: the closed form at th0 before, the filling solution
    after the step."""
    _, p0 = combustion_pressure_rise(w0, th0, 1.0)
    p_after, _ = manifold_step_pressure(np.asarray(t) - t_th, p0, w0, th1)
    return np.where(np.asarray(t) < t_th, p0, p_after)


def trapped_pressures(theta, t_th, w0):
    """(4, N) pressure each cylinder trapped at its last BDC before compression (p_man there;
    the initial p_man for a cylinder with no BDC since the start)."""
    last_bdc = [s + 4 * np.pi * np.floor((theta - s) / (4 * np.pi)) for s in IVC_THETA]
    return np.array([step_manifold(np.maximum(b - STEP_PHI0, 0.0) / w0, t_th, w0)
                     for b in last_bdc])


def test_throttle_step_does_not_step_the_torque(big_step):
    """At the step the torque just after equals the torque just before (the old quasi-steady
    manifold, every cylinder reading the current p_man, jumped by tens of N.m here)."""
    w0, t_th, res = big_step
    at = np.flatnonzero(res.time == t_th)[[0, -1]]  # the rows before and after the event
    assert res["engine.theta"][at[0]] == pytest.approx(STEP_THETA, abs=1e-9)
    assert res["engine.throttle"][at[0]] == 0.06 and res["engine.throttle"][at[1]] == 0.24
    cycle = (res.time < t_th) & (res["engine.theta"] >= STEP_THETA - 4 * np.pi)
    ripple = np.ptp(res["engine.tau"][cycle])  # peak-to-peak over the last cycle before
    jump = abs(res["engine.tau"][at[1]] - res["engine.tau"][at[0]])
    assert jump <= 1e-9 * ripple, f"torque step {jump:.3e} N.m (ripple {ripple:.1f} N.m)"
    old_jump = float(reference_torque(STEP_THETA, w0, 0.24, 1.0)
                     - reference_torque(STEP_THETA, w0, 0.06, 1.0))
    assert abs(old_jump) > 0.5 * ripple, (old_jump, ripple)  # 149 N.m against 120 N.m p-p
    # one sample later the torque has moved by the ripple's own slope only
    ref_next = reference_torque(res["engine.theta"][at[1] + 1], w0, 0.06, 1.0)
    ref_now = reference_torque(STEP_THETA, w0, 0.06, 1.0)
    moved = res["engine.tau"][at[1] + 1] - res["engine.tau"][at[1]]
    assert abs(moved - (ref_next - ref_now)) <= 1e-3 * ripple, (moved, ref_next - ref_now)


def test_manifold_fills_as_the_analytic_solution(big_step):
    """p_man after the 6 % -> 24 % step follows the exact solution of the filling equation and
    settles to the closed form at 24 %. Its 63 % time (29.4 ms at 1000 rpm) is about three times
    the time constant linearised at the final state (10.0 ms): over most of the rise the
    throttle flow is near choked and hardly grows with p_man, so the linearisation holds only for
    small steps (test_small_throttle_step_has_the_linearised_time_constant)."""
    w0, t_th, res = big_step
    t, p_man = res.time, res["engine.p_man"]
    expected = step_manifold(t, t_th, w0)
    err = np.max(np.abs(p_man / expected - 1))
    assert err <= 1e-9, f"p_man vs the analytic filling solution: relative {err:.2e}"
    _, p0 = combustion_pressure_rise(w0, 0.06, 1.0)
    _, p1 = combustion_pressure_rise(w0, 0.24, 1.0)
    assert abs(p_man[-1] / p1 - 1) <= 1e-6, (p_man[-1], p1)  # settled to the closed form
    assert abs(res["engine.p_man_ss"][-1] / p1 - 1) <= 1e-12
    after = t >= t_th
    t63 = np.interp(p0 + (1 - np.exp(-1)) * (p1 - p0), p_man[after], t[after]) - t_th
    _, time_at = manifold_step_pressure(0.0, p0, w0, 0.24)
    t63_exact = time_at(np.arcsin((p0 + (1 - np.exp(-1)) * (p1 - p0)) / ENGINE["p_amb"]))
    assert t63 == pytest.approx(t63_exact, rel=1e-3), (t63, t63_exact)
    tau_final, tau_start = manifold_time_constant(w0, 0.24), manifold_time_constant(w0, 0.06)
    assert tau_final < t63 < tau_start, (tau_final, t63, tau_start)


def test_small_throttle_step_has_the_linearised_time_constant(throttle_step_model):
    """Throttle 24 % -> 25 % at 1000 rpm: the 63 % time of p_man equals the time constant of the
    linearised filling equation, V_man/(R*T)/(k_w + beta^2/k_w) = 8.6 ms, within 10 %."""
    w0, t_th = STEP_RPM * RPM, 0.01
    res = simulate_throttle_step(throttle_step_model, 0.24, 0.01, t_th, t_th + 0.1)
    t, p_man = res.time, res["engine.p_man"]
    _, p0 = combustion_pressure_rise(w0, 0.24, 1.0)
    _, p1 = combustion_pressure_rise(w0, 0.25, 1.0)
    assert p1 - p0 > 200.0  # Pa
    assert abs(p_man[-1] / p1 - 1) <= 1e-6, (p_man[-1], p1)
    after = t >= t_th
    t63 = np.interp(p0 + (1 - np.exp(-1)) * (p1 - p0), p_man[after], t[after]) - t_th
    tau = manifold_time_constant(w0, 0.25)
    assert t63 == pytest.approx(tau, rel=0.1), (t63, tau)


def test_cylinders_keep_their_trapped_charge_after_the_step(big_step):
    """Cylinder 3 (at -120 deg, compressing, at the step) and cylinder 1 (at 60 deg, expanding)
    keep the pressure trajectory of the steady 6 % run, cylinder 3 including its combustion at
    885 deg, until their exhaust-to-intake blends (1240 and 1060 deg); their trapped pressures
    change only at their next BDCs (1440 and 1260 deg). The whole run matches numpy with the
    analytic manifold pressure and each cylinder's pressure at its last BDC."""
    w0, t_th, res = big_step
    theta = res["engine.theta"]
    keep = single_rows(res.time)
    charged = sparked_since(theta, STEP_PHI0)
    p_steady, _ = reference_cylinders(theta, w0, 0.06, 1.0, charged)
    p_man = step_manifold(res.time, t_th, w0)
    p_now, _ = reference_cylinders(theta, w0, 0.24, 1.0, charged, p_man=p_man,
                                   p_trap=[p_man] * 4)  # as if every cylinder read p_man
    _, p0 = combustion_pressure_rise(w0, 0.06, 1.0)
    for cyl, k, blend, bdc in ((3, 2, 1240, 1440), (1, 0, 1060, 1260)):
        kept = keep & (theta >= STEP_THETA) & (theta < blend * DEG)
        p_sim = res[f"engine.p[{cyl}]"]
        peak = np.max(p_sim[kept])
        err = np.max(np.abs(p_sim - p_steady[k])[kept])
        assert err <= 1e-9 * peak, f"cylinder {cyl}: {err:.3e} Pa from the steady 6 % run"
        assert np.max(np.abs(p_now[k] - p_steady[k])[kept]) > 0.1 * peak  # not vacuous
        before_bdc = (theta >= STEP_THETA) & (theta < bdc * DEG)
        assert np.allclose(res[f"engine.p_trap[{cyl}]"][before_bdc], p0, rtol=1e-12, atol=0), cyl
        assert res[f"engine.p_trap[{cyl}]"][-1] > 2.5 * p0, cyl
    p_ref, tau_ref = reference_cylinders(theta, w0, 0.24, 1.0, charged, p_man=p_man,
                                         p_trap=trapped_pressures(theta, t_th, w0))
    for i in range(4):
        trap_err = np.max(np.abs(res[f"engine.p_trap[{i + 1}]"] / trapped_pressures(
            theta, t_th, w0)[i] - 1)[keep])
        assert trap_err <= 1e-9, (i + 1, trap_err)
    scale = np.max(np.abs(tau_ref))
    err = np.max(np.abs(res["engine.tau"] - tau_ref)[keep])
    assert err <= 1e-9 * scale, f"max |T_ERT - reference| = {err:.3e} (scale {scale:.1f} N.m)"
