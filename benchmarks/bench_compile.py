"""Compile and simulation speed of whole models, beside a hand-written numpy/scipy ODE.

    python benchmarks/bench_compile.py [--sizes 100 400] [--repeat 3]

For examples/first.pshev and for chains of N inertias with springs (a .pshev model with
component arrays and for-loops), prints the compile time per phase (parse+flatten, DAE,
structure, code generation) cold and from the cache (a fresh process loading the compiled
model), and the simulation time next to a hand-written vectorised numpy right-hand side of the
same ODE, integrated by the same scipy method at the same tolerance. Figures are ratios from
one run on this machine.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CHAIN = (ROOT / "benchmarks" / "models" / "chain.pshev.in").read_text()


def hand_chain_rhs(n, J=0.01, c=1000.0, d=0.05, tau=1.0):
    """The same chain written by hand: phi'' = (tau_{k+1} - tau_k)/J, springs and dampers."""
    def rhs(t, y):
        phi, w = y[:n], y[n:]
        rel = np.diff(phi, prepend=0.0)
        wrel = np.diff(w, prepend=0.0)
        t_sd = c * rel + d * wrel
        acc = (np.append(t_sd[1:], 0.0) - t_sd) / J
        acc[-1] += tau / J
        return np.concatenate([w, acc])
    return rhs


def timed(f):
    t = time.perf_counter()
    out = f()
    return out, time.perf_counter() - t


def compile_phases(target, model=None):
    from pshev_dsl import api
    m = api.load(target, model)
    phases = {}
    _, phases["parse+flatten"] = timed(m.flat)
    _, phases["dae"] = timed(m.dae)
    _, phases["structure"] = timed(m.causal)
    _, phases["codegen"] = timed(lambda: m.compiled(use_cache=False))
    return m, phases


def cached_load_seconds(target, model, cache_dir):
    """A fresh process: load the cached model (first call compiles and stores it)."""
    code = ("import time; t=time.perf_counter(); from pshev_dsl import api; "
            f"api.load({target!r}, {model!r}).compiled(); "
            "import sys; print(time.perf_counter()-t, 'sympy' in sys.modules)")
    env = dict(os.environ, PSHEV_CACHE=cache_dir)
    subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True)
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    return float(out[0]), out[1] == "True"


def simulate_both(m, n, stop, tol, method):
    res, t_ours = timed(lambda: m.simulate(stop=stop, interval=stop / 500, tolerance=tol,
                                           method=method, progress=False))
    rhs = hand_chain_rhs(n)
    times = np.linspace(0, stop, 501)
    hand = "RK45" if method == "DOPRI5" else method  # scipy's copy of the same method
    sol, t_hand = timed(lambda: solve_ivp(rhs, (0, stop), np.zeros(2 * n), method=hand,
                                          t_eval=times, rtol=tol, atol=tol,
                                          max_step=stop / 500))  # as ours: the interval
    err = np.max(np.abs(res[f"inertia[{n}].w"] - sol.y[2 * n - 1]))
    return t_ours, t_hand, err, res.stats.rhs_calls, sol.nfev


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 400])
    ap.add_argument("--stop", type=float, default=0.5)
    ap.add_argument("--method", default="RK45")
    args = ap.parse_args()
    cache = tempfile.mkdtemp(prefix="pshev-bench-")
    os.environ["PSHEV_CACHE"] = cache
    rows = []
    first = str(ROOT / "examples" / "first.pshev")
    _, ph = compile_phases(first)
    cached, sym = cached_load_seconds(first, None, cache)
    rows.append(("first.pshev", ph, cached, sym))
    tmp = Path(tempfile.mkdtemp(prefix="pshev-chain-"))
    sims = []
    for n in args.sizes:
        path = tmp / f"chain{n}.pshev"
        path.write_text(CHAIN.format(n=n))
        m, ph = compile_phases(str(path))
        cached, sym = cached_load_seconds(str(path), None, cache)
        rows.append((f"chain {n}", ph, cached, sym))
        sims.append((n,) + simulate_both(m, n, args.stop, 1e-6, args.method))
    print(f"{'model':<14}{'flatten':>9}{'dae':>8}{'struct':>8}{'codegen':>9}{'cold':>8}"
          f"{'cached':>9}  sympy imported on cache hit")
    for name, ph, cached, sym in rows:
        cold = sum(ph.values())
        print(f"{name:<14}{ph['parse+flatten']:9.3f}{ph['dae']:8.3f}{ph['structure']:8.3f}"
              f"{ph['codegen']:9.3f}{cold:8.3f}{cached:9.3f}  {sym}")
    if len(rows) >= 3:
        c1 = sum(rows[1][1].values())
        c2 = sum(rows[-1][1].values())
        ratio = args.sizes[-1] / args.sizes[0]
        print(f"cold compile growth {args.sizes[0]} -> {args.sizes[-1]}: x{c2 / c1:.2f} "
              f"for x{ratio:.0f} the size")
    print(f"\nsimulation, {args.method}, rtol 1e-6, {args.stop} s:")
    print(f"{'n':>5}{'pshev s':>10}{'hand s':>9}{'ratio':>8}{'rhs calls':>11}{'hand nfev':>11}"
          f"{'max |dw|':>11}")
    for n, t_ours, t_hand, err, calls, nfev in sims:
        print(f"{n:5d}{t_ours:10.3f}{t_hand:9.3f}{t_ours / t_hand:8.2f}{calls:11d}{nfev:11d}"
              f"{err:11.2e}")


if __name__ == "__main__":
    main()
