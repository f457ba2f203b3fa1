"""The DSTE's noise variance (compiler/tuning/dste_noise.py) against a Monte Carlo run of its
discrete update, and the noise-aware GA: its gain is LMI-feasible and less noisy than (60)'s."""
from __future__ import annotations

import math

import numpy as np
import pytest

from compiler.tuning import dste_noise as D
from compiler.tuning.observer import build_problem, evaluate, resolve_parameters


@pytest.fixture(scope="module")
def problem():
    return build_problem(resolve_parameters({}))


def _dste_run(problem, L, noise, Ts=1e-3):
    """The block's update (PSHEV.DCCS.DSTE) in numpy, driven by noise on (y1, y2, F1, F2)."""
    l1, l2 = L
    A1, B1 = problem.A[0], problem.B[0]
    LG = l1 * problem.G[0] + l2 * problem.G[1]
    ex = math.exp(-LG * Ts)
    c0 = (1 - ex) / LG
    c1 = (Ts - c0) / (LG * Ts)
    eta, up, out = 0.0, 0.0, []
    for x1, x2, f1, f2 in noise:
        u = A1 * (x1 - x2) - (l1 * f1 + l2 * f2) - LG * ((B1 + l1) * x1 + (-B1 + l2) * x2)
        eta = ex * eta + c0 * up + c1 * (u - up)
        up = u
        out.append(eta + (B1 + l1) * x1 + (-B1 + l2) * x2)
    return np.array(out)


@pytest.mark.parametrize("LG", [250.0, 4000.0, 2e6])
def test_noise_variance_matches_monte_carlo(problem, LG):
    L = np.array([-0.0008487719499, 0.006515223106])
    L = L * LG / float(L @ problem.G_)
    sigma = (0.18, 0.0033, 17000.0, 0.0)
    rng = np.random.default_rng(1)
    n = rng.standard_normal((60000, 4)) * np.array(sigma)
    z = _dste_run(problem, L, n)[1000:]
    var = D.noise_variance(problem, L, sigma)
    assert np.var(z) == pytest.approx(var, rel=0.05)


def test_noise_criterion_prefers_the_smallest_feasible_gain(problem):
    import dataclasses

    noisy = dataclasses.replace(problem, noise=D.input_sigma())
    L = np.array([-0.0008487719499, 0.006515223106])
    small = evaluate(noisy, 1e-6, L)
    large = evaluate(noisy, 1e-6, L * 40)
    assert small.feasible and large.feasible
    assert small.e_lim == pytest.approx(large.e_lim, rel=1e-9)  # (59) ignores the size of L
    assert small.fitness < large.fitness


def test_committed_gain_is_the_noise_criterions(problem):
    """The ObserverGain record the DCCS reads: L*G at the decay-rate LMI (kappa_2 = 250)."""
    import os

    path = os.path.join(os.path.dirname(os.path.dirname(__file__)), "models", "PSHEV",
                        "ObserverGain.pshev")
    text = open(path).read()
    lg = float(text.split('LG(unit="1/s") = ')[1].split()[0])
    assert 250 <= lg < 260
