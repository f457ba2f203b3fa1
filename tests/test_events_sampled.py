"""Sampled controllers: a discrete PI speed controller (1 ms, zero-order hold) against the exact
ZOH discretisation of its plant (scipy.signal.cont2discrete), and the seed's discrete rate
limiter, eq (33), against the recursion itself."""
from __future__ import annotations

import math

import numpy as np
from scipy.signal import cont2discrete

from helpers import model_path, sampled_pi_reference


def simulate(name, **options):
    from pshev_dsl import api

    return api.load(model_path("events.pshev"), model=name).simulate(progress=False, **options)


def test_discrete_pi_matches_the_exact_zoh_discretisation():
    J, d, Kp, Ki, T, w_ref, stop = 0.5, 0.2, 2.0, 5.0, 1e-3, 10.0, 1.0
    res = simulate("SampledPI", interval=T, method="DOP853", tolerance=1e-12)
    Ad, Bd, *_ = cont2discrete((np.array([[-d / J]]), np.array([[1 / J]]), np.eye(1),
                                np.zeros((1, 1))), T, method="zoh")
    a, b = float(Ad[0, 0]), float(Bd[0, 0])
    n = int(round(stop / T))
    # the controller acts at t = 0, T, ..., then holds u
    ws, us = sampled_pi_reference(a, b, Kp, Ki, T, w_ref, n + 1)
    assert len(res.time) == n + 1 and np.allclose(res.time, T * np.arange(n + 1), atol=1e-12)
    assert np.max(np.abs(res["w"] - np.array(ws))) < 1e-9
    assert np.max(np.abs(res["u"] - np.array(us))) < 1e-8  # recorded after each sample
    assert res.stats.time_events == n + 1 - 1  # t = 0 is handled with the initial event


def test_discrete_rate_limiter_eq33_on_a_sine_command():
    rise, fall, dt, stop = 50.0, -80.0, 1e-3, 1.0
    res = simulate("RateLimited", interval=dt)
    n = int(round(stop / dt))
    t = dt * np.arange(n + 1)
    U = 10 * np.sin(2 * math.pi * 2 * t)
    Y = np.empty(n + 1)
    y = 0.0
    for k in range(n + 1):
        y = y + min(max(U[k] - y, fall * dt), rise * dt)
        Y[k] = y
    assert np.max(np.abs(res["limiter.y"] - Y)) < 1e-12
    # the limits were active: the sine rises at up to 126/s, the output at 50/s at most
    assert abs(np.max(np.diff(Y)) - rise * dt) < 1e-12 and abs(np.min(np.diff(Y)) - fall * dt) < 1e-12
    assert np.max(np.abs(res["limiter.y"] - U)) > 1.0
    # the plant integrates the held output: integral(t_k) = dt * sum(Y[:k])
    assert np.max(np.abs(res["integral"] - dt * np.concatenate([[0], np.cumsum(Y)[:-1]]))) < 1e-9
