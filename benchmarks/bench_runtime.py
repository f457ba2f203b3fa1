"""Benchmark: generated code vs a hand-written numpy rhs on a chain of N inertias with springs.

The CausalModel is built by hand (tests/test_runtime_models.py: `chain`), sorted as the
structure pass sorts it, so this measures code generation and the runtime alone. For each N:
compile time (cold, cache hit, load by key), the cost of one rhs call, and the simulation with
the same scipy method, tolerance and output points as a hand-written `solve_ivp` run of the
same ODE, as ratios from the same run.

    /work/venv/bin/python benchmarks/bench_runtime.py [N ...] [--stop 2.0] [--methods RK45 BDF]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

from test_runtime_models import chain  # noqa: E402

J, C, TAU = 1.0, 1e3, 1.0


def hand_rhs(n):
    """The same ODE written directly with numpy: states phi1, w1, phi2, w2, ..."""
    def rhs(t, y):
        phi, w = y[0::2], y[1::2]
        tau = C * (phi[1:] - phi[:-1])
        a = np.empty(n)
        a[0] = TAU
        a[1:] = -tau
        a[:-1] += tau
        dy = np.empty(2 * n)
        dy[0::2] = w
        dy[1::2] = a / J
        return dy
    return rhs


def hand_jac(n):
    from scipy.sparse import lil_matrix

    M = lil_matrix((2 * n, 2 * n))
    for i in range(n):
        M[2 * i, 2 * i + 1] = 1.0
        if i > 0:
            M[2 * i + 1, 2 * i - 2] += C / J
            M[2 * i + 1, 2 * i] -= C / J
        if i < n - 1:
            M[2 * i + 1, 2 * i + 2] += C / J
            M[2 * i + 1, 2 * i] -= C / J
    return M.tocsc()


def per_call(fn, x, number=2000) -> float:
    return min(timeit.repeat(lambda: fn(0.0, x), number=number, repeat=5)) / number


def best_of(fn, repeat=3) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def bench(n: int, stop: float, methods) -> None:
    from compiler.codegen import compile_causal, load_cached
    from compiler.runtime import simulate
    from scipy.integrate import solve_ivp

    t = time.perf_counter()
    model = chain(n, J=J, c=C, tau=TAU, stop=stop)
    t_build = time.perf_counter() - t
    t = time.perf_counter()
    compiled = compile_causal(model)  # cold: the cache folder is fresh
    t_cold = time.perf_counter() - t
    t_hit, _ = best_of(lambda: compile_causal(model))
    t_load, _ = best_of(lambda: load_cached(compiled.key))
    print(f"\nN = {n} inertias ({2 * n} states), rhs mode '{compiled.mode}'")
    print(f"  compile: cold {t_cold:.3f} s, cache hit {t_hit:.3f} s (hashing the CausalModel), "
          f"load by key {t_load * 1e3:.1f} ms; building the CausalModel by hand {t_build:.3f} s")

    fns = compiled.bind(compiled.parameters())
    x = np.random.default_rng(0).uniform(-1e-3, 1e-3, 2 * n)
    hand = hand_rhs(n)
    assert np.allclose(fns["rhs"](0.0, x), hand(0.0, x), rtol=1e-12, atol=1e-12)
    gen_call, hand_call = per_call(fns["rhs"], x), per_call(hand, x)
    print(f"  rhs call: generated {gen_call * 1e6:.2f} us, hand-written {hand_call * 1e6:.2f} us, "
          f"ratio {gen_call / hand_call:.2f}")

    times = np.linspace(0.0, stop, 501)
    x0 = np.zeros(2 * n)
    for method in methods:
        extra = {"jac": hand_jac(n)} if method in ("BDF", "Radau") else {}
        t_hand, ref = best_of(lambda: solve_ivp(hand, (0.0, stop), x0, method=method,
                                                rtol=1e-6, atol=1e-6, t_eval=times, **extra))
        runs = [simulate(compiled, method=method, tolerance=1e-6, progress=False)
                for _ in range(3)]
        res = runs[-1]
        t_ours = min(r.stats.wall["total"] for r in runs)
        integ = min(r.stats.wall["integration"] for r in runs)
        out_wall = min(r.stats.wall["output"] for r in runs)
        err = max(np.max(np.abs(res[name] - ref.y[i])) for i, name in
                  enumerate(compiled.state_names))
        print(f"  {method:6s} hand solve_ivp {t_hand:.3f} s ({ref.nfev} rhs calls) | ours: "
              f"integration {integ:.3f} s ({res.stats.rhs_calls} rhs calls, "
              f"{res.stats.steps} steps), ratio {integ / t_hand:.2f}; whole simulate "
              f"{t_ours:.3f} s incl. recording {len(res.names)} variables "
              f"({out_wall:.3f} s), ratio {t_ours / t_hand:.2f}; max |state diff| {err:.1e}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sizes", nargs="*", type=int, default=[100, 400])
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--methods", nargs="+", default=["RK45", "BDF"])
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as cache:
        os.environ["PSHEV_CACHE"] = cache
        for n in args.sizes:
            bench(n, args.stop, args.methods)


if __name__ == "__main__":
    main()
