"""The ECU's sensors (PSHEV.Sensors) and observers against independent numpy computations, and
the scenario's wiring: the DCCS reads the plant only through the sensors (on the flat model)."""
from __future__ import annotations

import math
import os

import numpy as np

HERE = os.path.dirname(__file__)
MODELS = os.path.join(HERE, "models", "sensors.pshev")
M = 2147483647


def run(model, stop, params=None):
    from pshev_dsl import api

    m = api.load(MODELS, model=f"SensorTests.{model}")
    return m.simulate(start=0.0, stop=stop, interval=1e-3, method="RK45", progress=False,
                      params=params or {})


def park_miller(seed: int, n: int):
    """The integer Park-Miller sequence, computed in Python integers."""
    out, s = [], seed
    for _ in range(n):
        s = (16807 * s) % M
        out.append(s)
    return out


def test_park_miller_reference_value():
    # Park & Miller (1988): 10000 steps from 1 give 1043618065
    assert park_miller(1, 10000)[-1] == 1043618065


def sensor_noise(seed, channel, f_noise, n, ts=1e-3):
    s0 = 1 + (12345 + 7919 * seed + 104729 * channel) % 2147483645
    seq = park_miller(s0, 2 * n)
    a = math.exp(-2 * math.pi * f_noise * ts)
    x, out = 0.0, []
    for k in range(n):
        s1, s2 = seq[2 * k], seq[2 * k + 1]
        g = math.sqrt(-2 * math.log(s1 / M)) * math.cos(2 * math.pi * s2 / M)
        x = a * x + math.sqrt(1 - a * a) * g
        out.append(x)
    return np.array(out)


def test_sensor_noise_is_the_seeded_park_miller_box_muller_sequence():
    r = run("Generator", 0.05)
    t = r.time
    k = np.round(t / 1e-3).astype(int)  # the sample at t = k ms is the (k+1)-th draw
    ref = sensor_noise(3, 2, 250.0, k[-1] + 1)
    assert np.max(np.abs(r["r.n"] - ref[k])) < 1e-12


def test_resolver_is_sampled_noisy_and_quantised():
    r = run("ResolverRamp", 0.1)
    t = r.time
    k = np.round(t / 1e-3).astype(int)
    q = 2 * math.pi / (4 * 4096)
    n = sensor_noise(1, 1, 250.0, k[-1] + 1)[k]
    phi = 3 + 250 * t + 0.1 * np.sin(300 * t)
    ref = q * np.floor(phi / q + n + 0.5)
    assert np.max(np.abs(r["r.y"] - ref)) < 1e-9
    err = r["r.y"] - phi
    assert 0.5 * q < np.std(err) < 2 * q  # one LSB of noise plus the quantisation


def test_torque_feedback_lag_bias_and_noise():
    r = run("Torque", 0.05)
    t = r.time
    k = np.round(t / 1e-3).astype(int)
    n = sensor_noise(2, 4, 250.0, k[-1] + 1)
    b = 1 - math.exp(-1e-3 / 1e-3)
    x, ref = 0.0, []
    for kk in range(k[-1] + 1):
        x = x + b * ((20 + 1000 * kk * 1e-3) - x)
        ref.append(x + 1.5 + 0.7 * n[kk])
    assert np.max(np.abs(r["s.y"] - np.array(ref)[k])) < 1e-9


def test_noise_zero_gives_ideal_readings():
    r = run("ResolverRamp", 0.05, params={"r.noise": 0})
    phi = 3 + 250 * r.time + 0.1 * np.sin(300 * r.time)
    assert np.max(np.abs(r["r.y"] - phi)) < 1e-12


def test_motor_observer_tracks_speed_and_reaction_torque():
    """Against the true rotor it observes (exact angle, the command through the current lag):
    the speed within 0.5 rad/s after 50 ms and the reaction torque within 2 N.m of its 10 N.m
    at 8 Hz (the random-walk model lags a sinusoid: ~10 degrees at 8 Hz, 52 at 40 Hz, the
    bound docs/mt.md measures)."""
    r = run("Observer", 0.3)
    t = r.time
    late = t > 0.05
    assert np.max(np.abs(r["obs.w"][late] - r["w"][late])) < 0.5
    assert np.max(np.abs(r["obs.S"][late] - r["S"][late])) < 2.0


SENSOR_OUTPUTS = {"resolverMG1.y", "resolverMG2.y", "crank.y", "torqueMG1.y", "torqueMG2.y",
                  "wheelSensor.y", "pressureSensor.y", "demand.y", "accel.y"}
PLANT_INPUTS = {"plant.tauMG1_ref", "plant.tauMG2_ref", "plant.throttle", "plant.ignition",
                "plant.mg1.tau_ref", "plant.mg2.tau_ref", "plant.engine.throttle",
                "plant.engine.ignition"}


def _symbols(e):
    """Variable names of an equation (pre(x) counts as x)."""
    names = {str(s) for s in (e.lhs.free_symbols | e.rhs.free_symbols)}
    return {n[4:-1] if n.startswith("pre(") else n for n in names}


def test_the_controller_reads_the_plant_only_through_the_sensors():
    from pshev_dsl import api

    flat = api.load("PSHEV.Scenarios.ModeTransition").flat()
    crossing = [e for e in flat.equations
                if any(s.startswith("dccs.") for s in _symbols(e))
                and any(not s.startswith("dccs.") for s in _symbols(e))]
    outside = set().union(*(_symbols(e) for e in crossing)) - {
        s for e in crossing for s in _symbols(e) if s.startswith("dccs.")}
    assert outside <= SENSOR_OUTPUTS | PLANT_INPUTS, sorted(outside - SENSOR_OUTPUTS - PLANT_INPUTS)
    assert {"resolverMG1.y", "resolverMG2.y", "crank.y", "torqueMG1.y", "torqueMG2.y",
            "wheelSensor.y", "pressureSensor.y"} <= outside
    # the plant's inputs keep their names and are driven by the controller's outputs
    for name in ("plant.tauMG1_ref", "plant.tauMG2_ref", "plant.throttle", "plant.ignition"):
        assert any(name in _symbols(e) for e in crossing), name
    # no when-clause of the controller reads a plant variable
    for wc in flat.when_clauses:
        for branch in wc.branches:
            text = str(branch)
            if "dccs." in text:
                assert "plant." not in text, text[:200]
    # no parameter of the controller is computed from the plant's (its model is its own)
    for v in flat.variables:
        if v.name.startswith("dccs.") and v.binding is not None:
            used = {str(x) for x in getattr(v.binding, "free_symbols", ())}
            assert not any(n.startswith("plant.") for n in used), (v.name, v.binding)
    # every plant variable reaches the controller only through a sensor block
    plant_side = [e for e in flat.equations if any(s.startswith("plant.") for s in _symbols(e))
                  and any(s.startswith("dccs.") for s in _symbols(e))]
    assert all(_symbols(e) & PLANT_INPUTS for e in plant_side)
