"""Scaling of `causalize` on the benchmark chain (N inertias, a Spring and a Damper in parallel
between neighbours), and the pieces that make it scale without changing the result.

* The causal model of the chain at N=20 matches a hand-written ODE (tolerance 1e-9 relative)
  with the same states as before the rewrite: every damper's phi_rel and w_rel, chosen
  statically.
* The sparse column choice (`pivoting.pick`) gives exactly the columns and pivots of a plain
  dense elimination (written out here as the reference) on random matrices, in its sparse and
  its dense stage.
* `derivatives.partial` equals `sympy.diff`.
* Slow: causalize(400) / causalize(100) stays near the linear 4 (bound 6; it was ~16 before).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import sympy
from sympy import Symbol as S

from compiler.structure import causalize
from compiler.structure import pivoting
from compiler.structure.derivatives import partial
from compiler.structure.evaluate import evaluate
from pshev_dsl import api

J, C, D, TAU = 0.01, 1000.0, 0.05, 1.0

CHAIN = (Path(__file__).resolve().parents[1] / "benchmarks" / "models" /
         "chain.pshev.in").read_text()  # the model bench_compile.py times


def chain_dae(tmp_path, n):
    path = tmp_path / f"chain{n}.pshev"
    path.write_text(CHAIN.format(n=n))
    return api.load(str(path)).dae()


def hand_accelerations(phi_rel: np.ndarray, w_rel: np.ndarray) -> np.ndarray:
    """J a_k = t_{k+1} - t_k with element torque t_k = c phi_rel_k + d w_rel_k, t_{n+1} = tau."""
    t = C * phi_rel + D * w_rel
    return (np.append(t[1:], TAU) - t) / J


def test_chain_of_20_matches_the_hand_ode_with_the_same_states(tmp_path):
    n = 20
    cm = causalize(chain_dae(tmp_path, n))
    want = [f"damper[{k}].{v}" for k in range(1, n + 1) for v in ("phi_rel", "w_rel")]
    assert [s.name for s in cm.states] == want
    assert cm.dummy_choices and all(c.static for c in cm.dummy_choices)
    rng = np.random.default_rng(20)
    phi_rel, w_rel = rng.normal(size=n), rng.normal(size=n)
    states = {S(f"damper[{k + 1}].phi_rel"): phi_rel[k] for k in range(n)}
    states.update({S(f"damper[{k + 1}].w_rel"): w_rel[k] for k in range(n)})
    values = evaluate(cm, states)
    a = hand_accelerations(phi_rel, w_rel)
    got_a = np.array([values[S(f"inertia[{k + 1}].a")] for k in range(n)])
    got_dw = np.array([values[S(f"der(damper[{k + 1}].w_rel)")] for k in range(n)])
    got_dphi = np.array([values[S(f"der(damper[{k + 1}].phi_rel)")] for k in range(n)])
    scale = np.max(np.abs(a))
    assert np.allclose(got_a, a, rtol=0, atol=1e-9 * scale)
    assert np.allclose(got_dw, np.diff(a, prepend=0.0), rtol=0, atol=1e-9 * scale)
    assert np.allclose(got_dphi, w_rel, rtol=0, atol=1e-12)
    w = np.array([values[S(f"inertia[{k + 1}].w")] for k in range(n)])
    assert np.allclose(w, np.cumsum(w_rel), rtol=0, atol=1e-12)


def reference_pick(a: np.ndarray, groups):
    """The dense elimination the sparse one must reproduce exactly (the pre-rewrite code)."""
    def best(rows, cols):
        if not rows or not cols:
            return 0.0, None, None
        sub = np.abs(a[np.ix_(rows, cols)])
        i, j = np.unravel_index(int(np.argmax(sub)), sub.shape)
        return float(sub[i, j]), rows[i], cols[j]

    a = a.copy()
    rows, free = list(range(a.shape[0])), list(range(a.shape[1]))
    tol = pivoting.PIVOT_TOLERANCE * max(1.0, float(np.abs(a).max(initial=0.0)))
    chosen, pivots = [], []
    while rows:
        pick = None
        for rank in sorted({g[0] for g in groups}):
            in_rank = [c for c in free if groups[c][0] == rank]
            top, r, c = best(rows, in_rank)
            if top <= tol:
                continue
            loose, rl, cl = best(rows, [c for c in in_rank if groups[c][1] == 0])
            pick = (rl, cl) if loose > max(tol, pivoting.FIXED_PREFERENCE * top) else (r, c)
            break
        if pick is None:
            return None, None
        r, c = pick
        rows.remove(r)
        free.remove(c)
        if rows:
            a[rows, :] -= np.outer(a[rows, c] / a[r, c], a[r, :])
        chosen.append(c)
        pivots.append(abs(float(a[r, c])))
    return chosen, pivots


def random_case(rng):
    m = int(rng.integers(1, 10))
    n = int(rng.integers(m, m + 7))
    values = [lambda s: rng.choice([-1.0, 1.0, 2.0, -0.5], size=s),  # ties everywhere
              lambda s: rng.normal(size=s),
              lambda s: rng.choice([1.0, 1e-4, 1e-12, -3.0, 0.1], size=s)][int(rng.integers(3))]
    a = np.where(rng.uniform(size=(m, n)) < rng.uniform(0.1, 0.8), values((m, n)), 0.0)
    if m > 1 and rng.uniform() < 0.2:
        a[-1] = 2.0 * a[0]  # singular
    groups = [(int(rng.choice([0, 1, 2, 3, 4, 5])), int(rng.integers(2))) for _ in range(n)]
    return a, groups


@pytest.mark.parametrize("crowded", [pivoting.CROWDED, 0.0, float("inf")],
                         ids=["default", "dense-at-once", "sparse-only"])
def test_sparse_pick_equals_dense_elimination(monkeypatch, crowded):
    monkeypatch.setattr(pivoting, "CROWDED", crowded)
    rng = np.random.default_rng(1993)
    singular = 0
    for _ in range(600):
        a, groups = random_case(rng)
        rows = [{j: float(v) for j, v in enumerate(row) if v != 0.0} for row in a]
        want = reference_pick(a, groups)
        assert pivoting.pick(rows, groups) == want, (a, groups)
        singular += want[0] is None
    assert 0 < singular < 600  # both outcomes were exercised


def test_partial_equals_sympy_diff():
    x, y, p, t = sympy.symbols("x y p time")
    exprs = [3 * x + y, -p * x * y + x, x ** 2 * p - sympy.sin(x) * y, p * (x - y) + t * x,
             sympy.Piecewise((x, y > 0), (-x, True)) + x * y, x, 2 * p, x * sympy.exp(x)]
    for e in exprs:
        for v in (x, y, t):
            assert partial(e, v) == sympy.diff(e, v)


def cpu_seconds(dae) -> float:
    start = time.process_time()
    causalize(dae)
    return time.process_time() - start


@pytest.mark.slow
def test_causalize_grows_about_linearly_from_100_to_400(tmp_path):
    """Best of two warm runs each (CPU time, so other processes on the machine count less)."""
    small, large = chain_dae(tmp_path, 100), chain_dae(tmp_path, 400)
    cpu_seconds(small), cpu_seconds(large)  # warm sympy's caches for both alike
    t_small = min(cpu_seconds(small) for _ in range(2))
    t_large = min(cpu_seconds(large) for _ in range(2))
    assert t_large / t_small < 6.0, f"causalize: {t_small:.2f} s at 100, {t_large:.2f} s at 400"
