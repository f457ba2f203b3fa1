"""PSHEV.RippleEngine (seed eq 1) driven at constant crank speed: torque against an independent
numpy evaluation of the same equations, ripple frequency, and the trends of seed Figs 3-4."""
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


def reference_torque(theta, w, throttle, ignition, dw=0.0, e=ENGINE):
    """T_ERT(theta, w, dw/dt) of the four cylinders, written independently in numpy."""
    r, l, Ap = e["stroke"] / 2, e["l_rod"], np.pi / 4 * e["bore"] ** 2
    Vd = Ap * e["stroke"]
    Vc = Vd / (e["eps_c"] - 1)
    Vmax = Vc + Vd
    A_th = e["A_leak"] + e["A_full"] * (1 - np.cos(np.clip(throttle, 0, 1) * np.pi / 2))
    eta_v = e["eta_v_max"] - (e["eta_v_max"] - e["eta_v_min"]) * np.maximum(
        1 - abs(w) / e["w_peak"], 0) ** 2
    RT = e["R_gas"] * e["T_man"]
    flow_cyl = eta_v * 4 * Vd / (4 * np.pi * RT) * w  # cylinder intake flow per unit p_man
    flow_throttle = 0.6847 * A_th / np.sqrt(RT)  # choked-capped throttle flow per unit p_amb
    p_man = e["p_amb"] / np.sqrt(1 + (flow_cyl / flow_throttle) ** 2)
    eta_heat = e["eta_comb"] * max(1 - e["f_heat"] * np.sqrt(e["w_heat"] / max(abs(w), 1.0)), 0)
    m_air = eta_v * p_man * Vd / RT
    dp_comb = (e["kappa"] - 1) * ignition * eta_heat * m_air / e["AFR"] * e["LHV"] / Vc
    p_tdc = p_man * (Vmax / Vc) ** e["n_c"]
    gas = inertia_cw = inertia_acc = xp_sq = 0.0
    for tdc in FIRING_TDC:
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
        comb = x_b * dp_comb * (Vc / V) ** e["n_b"]
        s_ev = smoothstep((alpha - e["alpha_evo"]) / e["dalpha_evo"])
        s_iv = smoothstep((alpha - e["alpha_ivo"]) / e["dalpha_ivo"])
        p = np.select(
            [alpha < -np.pi, alpha < 0, alpha < e["alpha_ivo"]],
            [p_man + 0 * alpha, p_man * (Vmax / V) ** e["n_c"] + comb,
             (1 - s_ev) * (p_tdc * (Vc / V) ** e["n_e"] + comb) + s_ev * e["p_exh"]],
            (1 - s_iv) * e["p_exh"] + s_iv * p_man)
        gas = gas + (p - e["p_amb"]) * Ap * xp
        inertia_cw = inertia_cw + xp * xpp
        xp_sq = xp_sq + xp**2
    inertia = -e["m_rec"] * (inertia_cw * w**2 + xp_sq * dw)
    friction = -4 * e["tau_f0"] * np.tanh(w / e["w_f"]) - e["c_p"] * xp_sq * w
    return gas + inertia + friction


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
    expected = reference_torque(res["engine.theta"], rpm * RPM, throttle, ignition)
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
