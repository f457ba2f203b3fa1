"""Benchmark: the hybrid runtime against hand-written scipy implementations of the same models.

1. SampledDrivetrain (benchmarks/models/sampled_drivetrain.pshev): a PI speed controller with
   anti-windup sampled every 1 ms (zero-order hold) on a motor-shaft-load drivetrain, 6 s
   simulated = 6000 samples. Hand-written: the same ODE and controller in plain Python, one
   scipy OdeSolver per sample interval started with the last step size (the cheapest honest
   restart), and, for reference, `solve_ivp` per interval.
2. Examples.CoupledClutches (MSL): three clutches with the friction state machine. Hand-written:
   the clutch configurations (free / locked / sliding +-1) chosen at each event, a linear solve
   for the accelerations and locked torques in the rhs, `solve_ivp` with terminal event
   functions (relative speed through zero, locked torque at its limit, normal force through
   zero) between configuration changes.
Both implementations use the same method and tolerances; the table gives wall time (best of
`--repeat`), integrator steps, rhs calls and events, and the ratio ours / hand-written. The
targets: the sampled case at least 10x faster than real time and at most 1.5x the hand-written.

    /work/venv/bin/python benchmarks/bench_events.py [--methods RK45 LSODA DOPRI5] [--repeat 3]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DRIVETRAIN = ROOT / "benchmarks" / "models" / "sampled_drivetrain.pshev"
P = dict(T=1e-3, Kp=2.0, Ki=10.0, w_ref=100.0, tau_max=40.0, Jm=0.05, Jl=0.5, c=2000.0,
         d=2.0, dl=0.3, stop=6.0)


# ------------------------------------------------------------------ 1. the sampled drivetrain
def drivetrain_rhs(u, p=P):
    Jm, Jl, c, d, dl = p["Jm"], p["Jl"], p["c"], p["d"], p["dl"]

    def rhs(t, y):
        phi_rel, w_rel, phi_l, w_l = y.tolist()  # shaft angle/speed (load - motor), load
        tau = c * phi_rel + d * w_rel
        a_l = (-tau - dl * w_l) / Jl
        a_m = (u[0] + tau) / Jm
        return np.array([w_rel, a_l - a_m, w_l, a_l])
    return rhs


def controller(w_l, xi, p=P):
    e = p["w_ref"] - w_l
    v = p["Kp"] * e + p["Ki"] * (xi + p["T"] * e)
    if abs(v) < p["tau_max"]:
        xi += p["T"] * e
    return min(max(v, -p["tau_max"]), p["tau_max"]), xi


def drivetrain_by_hand(method, tol, use_solve_ivp=False):
    """(final load speed, steps, rhs calls, samples); DOPRI5 by hand is scipy's RK45."""
    import scipy.integrate as si

    method = "RK45" if method == "DOPRI5" else method

    n = int(round(P["stop"] / P["T"]))
    u, xi = [0.0], 0.0
    rhs = drivetrain_rhs(u)
    y = np.zeros(4)
    steps = nfev = 0
    h = None
    for k in range(n):
        t0, t1 = k * P["T"], (k + 1) * P["T"]
        u[0], xi = controller(y[3], xi)
        if use_solve_ivp:
            sol = si.solve_ivp(rhs, (t0, t1), y, method=method, rtol=tol, atol=tol)
            y, nfev, steps = sol.y[:, -1], nfev + sol.nfev, steps + len(sol.t) - 1
            continue
        solver = getattr(si, method)(rhs, t0, y, t1, rtol=tol, atol=tol,
                                     first_step=min(h, t1 - t0) if h else None)
        while solver.status == "running":
            solver.step()
            steps += 1
        h, y, nfev = solver.step_size, solver.y, nfev + solver.nfev
    u[0], xi = controller(y[3], xi)  # the sample at the stop time
    return y[3], steps, nfev, n + 1


def bench_drivetrain(methods, repeat):
    from pshev_dsl import api

    model = api.load(str(DRIVETRAIN))
    model.compiled()
    rows = []
    for method in methods:
        (res, ours), ((w_hand, steps, nfev, samples), hand), (_, ivp) = interleaved(
            [lambda: model.simulate(method=method, progress=False),
             lambda: drivetrain_by_hand(method, 1e-6),
             lambda: drivetrain_by_hand(method, 1e-6, use_solve_ivp=True)], repeat)
        st = res.stats
        rows.append((method, ours, st.steps, st.rhs_calls, st.time_events + 1, hand, steps,
                     nfev, samples, ivp, abs(res["load.w"][-1] - w_hand)))
    print(f"SampledDrivetrain: 1 ms PI on a drivetrain, {P['stop']:g} s simulated")
    print(f"{'method':7} {'ours s':>7} {'x real':>6} {'steps':>6} {'rhs':>6} {'samples':>7} | "
          f"{'hand s':>7} {'steps':>6} {'rhs':>6} | {'ratio':>5} | {'solve_ivp s':>11} "
          f"| {'|dw| end':>8}")
    for (m, ours, s, r, ev, hand, hs, hr, n, ivp, dw) in rows:
        print(f"{m:7} {ours:7.3f} {P['stop'] / ours:6.1f} {s:6d} {r:6d} {ev:7d} | "
              f"{hand:7.3f} {hs:6d} {hr:6d} | {ours / hand:5.2f} | {ivp:11.3f} | {dw:8.1e}")


# ------------------------------------------------------------------ 2. CoupledClutches
CC = dict(fn_max=20.0, mu=0.5, peak=1.1, T2=0.4, T3=0.9, stop=1.5)
FREE, LOCKED = "free", "locked"


def clutch_forces(t):
    s = math.sin(2 * math.pi * 0.2 * t + 1.570796326794897)
    return [CC["fn_max"] * s, CC["fn_max"] * (t >= CC["T2"]), CC["fn_max"] * (t >= CC["T3"])]


def accelerations(t, w, config, fn):
    """Accelerations of J1..J4 and the torques of the locked clutches (linear solve)."""
    locked = [k for k, c in enumerate(config) if c == LOCKED]
    n = 4 + len(locked)
    A, b = np.zeros((n, n)), np.zeros(n)
    A[:4, :4] = np.eye(4)  # J = 1
    b[0] = 10 * math.sin(2 * math.pi * 5 * t)
    for k, c in enumerate(config):  # torque T on J_k, -T on J_k+1
        if c in (FREE, LOCKED):
            continue
        T = c * CC["mu"] * max(fn[k], 0.0)
        b[k] += T
        b[k + 1] -= T
    for j, k in enumerate(locked):
        A[k, 4 + j], A[k + 1, 4 + j] = -1.0, 1.0
        A[4 + j, k], A[4 + j, k + 1] = -1.0, 1.0  # a_k+1 - a_k = 0
    z = np.linalg.solve(A, b)
    return z[:4], dict(zip(locked, z[4:]))


def sliding_direction(t, w, config, k, fn):
    """+1 or -1: the sliding direction consistent with the relative acceleration."""
    for s in (1, -1):
        trial = list(config)
        trial[k] = s
        a, _ = accelerations(t, w, trial, fn)
        if s * (a[k + 1] - a[k]) > 0:
            return s
    return 1


def choose(t, w, config, k, fn):
    """The configuration of clutch k at an event (MSL semantics: stick if the torque needed
    stays within peak*mu*fn, else slide)."""
    if fn[k] <= 0:
        return FREE
    w_rel = w[k + 1] - w[k]
    if abs(w_rel) > 1e-8:
        return 1 if w_rel > 0 else -1
    trial = list(config)
    trial[k] = LOCKED
    _, torques = accelerations(t, w, trial, fn)
    if abs(torques[k]) <= CC["peak"] * CC["mu"] * fn[k]:
        return LOCKED
    return sliding_direction(t, w, config, k, fn)


def coupled_clutches_by_hand(method, tol):
    """(final state, steps, rhs calls, events) of a configuration-switching solve_ivp loop."""
    method = "RK45" if method == "DOPRI5" else method  # scipy's copy of the same method
    from scipy.integrate import solve_ivp

    y = np.array([0, 0, 0, 0, 10.0, 0, 0, 0])  # phi1..4, w1..4
    t, config = 0.0, [FREE, FREE, FREE]
    config = [choose(0.0, y[4:], config, k, clutch_forces(0.0)) for k in range(3)]
    steps = nfev = events = 0
    for t_end in (CC["T2"], CC["T3"], CC["stop"]):
        while t < t_end:
            def rhs(tt, yy, config=tuple(config)):
                a, _ = accelerations(tt, yy[4:], config, clutch_forces(tt))
                return np.concatenate([yy[4:], a])

            fns = [event_function(k, tuple(config)) for k in range(3)] + \
                [force_event(config[0] == FREE)]
            sol = solve_ivp(rhs, (t, t_end), y, method=method, rtol=tol, atol=tol, events=fns)
            steps, nfev = steps + len(sol.t) - 1, nfev + sol.nfev
            t, y = float(sol.t[-1]), sol.y[:, -1].copy()
            if sol.status == 1:
                events += 1
                fn = clutch_forces(t + 1e-9)  # after the event (a force passing zero)
                hit = [k for k in range(3) if len(sol.t_events[k])]
                hit += [0] if len(sol.t_events[3]) else []
                for k in hit:
                    if config[k] == LOCKED and fn[k] > 0:  # break-away: the torque limit
                        config[k] = sliding_direction(t, y[4:], config, k, fn)
                    else:
                        config[k] = choose(t, y[4:], config, k, fn)
        if t < CC["stop"]:  # a clutch engages (time event)
            fn = clutch_forces(t)
            config = [choose(t, y[4:], config, k, fn) for k in range(3)]
            events += 1
    return y, steps, nfev, events


def event_function(k, config):
    """Clutch k leaves its configuration: sliding stops, or a locked torque exceeds the limit."""
    c = config[k]
    if c == LOCKED:
        def g(t, y):
            fn = clutch_forces(t)
            _, torques = accelerations(t, y[4:], config, fn)
            return CC["peak"] * CC["mu"] * fn[k] - abs(torques[k])
    elif c == FREE:
        def g(t, y):
            return 1.0
    else:
        def g(t, y):
            return (y[5 + k] - y[4 + k]) * c + 1e-12
    g.terminal, g.direction = True, -1
    return g


def force_event(free: bool):
    """The normal force of clutch 1 passes through zero (up when free, else down)."""
    def g(t, y):
        return clutch_forces(t)[0]
    g.terminal, g.direction = True, (1 if free else -1)
    return g


def bench_coupled_clutches(methods, repeat):
    from pshev_dsl import api

    model = api.load("Examples.CoupledClutches")
    model.compiled()
    print("\nExamples.CoupledClutches (MSL), 1.5 s simulated")
    print(f"{'method':7} {'ours s':>7} {'steps':>6} {'rhs':>6} {'events':>6} | {'hand s':>7} "
          f"{'steps':>6} {'rhs':>6} {'events':>6} | {'ratio':>5} | {'|dJ1.w| end':>10}")
    for method in methods:
        (res, ours), ((y, steps, nfev, events), hand) = interleaved(
            [lambda: model.simulate(method=method, progress=False, interval=5e-4),
             lambda: coupled_clutches_by_hand(method, 1e-6)], repeat)
        st = res.stats
        print(f"{method:7} {ours:7.3f} {st.steps:6d} {st.rhs_calls:6d} "
              f"{st.state_events + st.time_events:6d} | {hand:7.3f} {steps:6d} {nfev:6d} "
              f"{events:6d} | {ours / hand:5.2f} | {abs(res['J1.w'][-1] - y[4]):10.1e}")


# ------------------------------------------------------------------ helpers
def interleaved(runs, repeat):
    """[(result of the last run, best wall time), ...]: the runs take turns, so that a
    change of the machine's load during the benchmark affects all of them alike."""
    best = [math.inf] * len(runs)
    out = [None] * len(runs)
    for _ in range(repeat):
        for i, run in enumerate(runs):
            t0 = time.perf_counter()
            out[i] = run()
            best[i] = min(best[i], time.perf_counter() - t0)
    return list(zip(out, best))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["RK45", "LSODA", "DOPRI5"])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    import scipy.integrate  # noqa: F401  (imported once, outside the timings)
    bench_drivetrain(args.methods, args.repeat)
    bench_coupled_clutches(args.methods, args.repeat)


if __name__ == "__main__":
    main()
