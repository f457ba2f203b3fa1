"""Scaling of the structural analysis: chains of inertias with springs, and with ideal gears.

Checks the causal blocks numerically against hand-written accelerations (tolerance 1e-9) and
that a chain of 400 inertias (about 5000 flat equations) causalizes within a few seconds.
"""
from __future__ import annotations

import math
import time

import numpy as np
import sympy
from sympy import Symbol as S

from compiler.structure import causalize
from compiler.structure.causal import Assign, LinearSystem
from compiler.structure.evaluate import evaluate
from test_structure_models import Flat, chain, ideal_gear, inertia, torque

C, J = 1.0e3, 1.0


def chain_accelerations(phi: np.ndarray, t: float) -> np.ndarray:
    """Hand-written: torque sin(t) on inertia 1, springs c*(phi[i+1] - phi[i])."""
    spring = C * np.diff(phi)
    a = np.zeros_like(phi)
    a[0] = math.sin(t)
    a[:-1] += spring
    a[1:] -= spring
    return a / J


def test_chain_of_400_inertias_is_right():
    """(Its speed is measured in benchmarks/bench_compile.py and by the growth ratio below.)"""
    n = 400
    dae = chain(n, C, J)
    cm = causalize(dae)
    assert len(cm.states) == 2 * n and all(isinstance(b, Assign) for b in cm.blocks)
    assert len(dae.equations) - len(cm.blocks) == len(cm.aliases)  # one equation per alias
    rng = np.random.default_rng(400)
    phi, w = rng.normal(size=n), rng.normal(size=n)
    point = {S(f"inertia[{i + 1}].phi"): phi[i] for i in range(n)}
    point.update({S(f"inertia[{i + 1}].w"): w[i] for i in range(n)})
    values = evaluate(cm, point, time=0.3)
    got = np.array([values[S(f"inertia[{i + 1}].a")] for i in range(n)])
    assert np.allclose(got, chain_accelerations(phi, 0.3), rtol=1e-9, atol=1e-9)
    assert all(abs(values[S(f"der(inertia[{i + 1}].phi)")] - w[i]) < 1e-12 for i in range(n))


def test_chain_time_grows_about_linearly():
    """causalize(400) / causalize(100) stays far from the quadratic 16 (measured ~4.5)."""
    small, large = chain(100, C, J), chain(400, C, J)
    causalize(small)  # warm sympy's caches for both runs alike

    def best_of_two(dae):
        times = []
        for _ in range(2):
            start = time.perf_counter()
            causalize(dae)
            times.append(time.perf_counter() - start)
        return min(times)
    assert best_of_two(large) / best_of_two(small) < 10.0


def gear_chain(n, ratio=1.5):
    """A torque on the first of n inertias coupled rigidly by n-1 ideal gears (index 3)."""
    m = Flat(f"GearChain{n}")
    prev = torque(m, "torque", sympy.sin(S("time")))
    for i in range(1, n + 1):
        fa, fb = inertia(m, f"inertia[{i}]", 1.0 + 0.1 * i)
        m.connect(prev, fa)
        if i < n:
            ga, gb = ideal_gear(m, f"gear[{i}]", ratio)
            m.connect(fb, ga)
            prev = gb
    return m.dae()


def rigid_acceleration(n, t, ratio=1.5):
    """a_1 = tau / sum_k J_k / ratio^(2(k-1)) for the rigid gear train."""
    return math.sin(t) / sum((1.0 + 0.1 * k) / ratio ** (2 * (k - 1)) for k in range(1, n + 1))


def test_gear_chain_keeps_one_state_pair():
    for n, torn in ((8, True), (30, False)):
        cm = causalize(gear_chain(n))
        assert [s.name for s in cm.states] == ["inertia[1].phi", "inertia[1].w"]
        (system,) = [b for b in cm.blocks if isinstance(b, LinearSystem)]
        assert (len(system.unknowns) == 1) == torn  # long chains are not torn (nesting depth)
        values = evaluate(cm, {s: 0.2 for s in cm.states}, time=0.9)
        a1 = rigid_acceleration(n, 0.9)
        assert abs(values[S("inertia[1].a")] - a1) < 1e-9 * abs(a1)
        assert abs(values[S(f"inertia[{n}].a")] - a1 / 1.5 ** (n - 1)) < 1e-9 * abs(a1)
