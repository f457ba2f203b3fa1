"""What bounds the compliant plant's integration speed: its modes, its forced vibration, steps.

    python benchmarks/bench_compliant.py [--window 0.5]

On bench_plant.py's PlantMTCompliant over [0, window] (no backlash event before t = 1.19):
  1. the modes: eigenvalues of the generated Jacobian at three instants of a DOPRI5 run
     (frequency, damping ratio, angle from the negative real axis);
  2. the forced vibration: the largest spectral line above 1 kHz of each speed over the
     window's second half (DOPRI5 at 1e-9, every 2 us), its amplitude against the speed;
  3. steps, rhs calls and CPU seconds (less sensitive to a shared machine's load than wall
     seconds) of DOPRI5 and CVODE at tolerances 1e-3..1e-8,
     with CVODE's own counters at 1e-6 (cvode.CVodeSolver.counters);
  4. the real-time factor each tolerance's DOPRI5 step rate would give over 6 s.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
TOLERANCES = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
SPEEDS = ("plant.gears.w_a", "plant.gears.w_b", "plant.mg1.w", "plant.mg2.w",
          "plant.halfShaft.w_rel", "plant.vehicle.w")


def load():
    import bench_plant as B

    from pshev_dsl import api

    tmp = Path(tempfile.mkdtemp(prefix="pshev-compliant-")) / "plant_mt_compliant.pshev"
    tmp.write_text(B.EXAMPLE.read_text() + B.COMPLIANT)
    return api.load(str(tmp), model="PlantMTCompliant")


def modes(m, window):
    c = m.compiled()
    ns = c.namespace()
    fns = ns["bind"](list(ns["parameters"]([None] * len(c.parameter_names))) +
                     list(c.discrete_starts))
    res = m.simulate(progress=False, stop=window, method="DOPRI5", interval=1e-3)
    print(f"1. modes (eigenvalues of the Jacobian, {c.n_states} states)")
    for t in (0.2 * window, 0.6 * window, 0.98 * window):
        k = int(np.searchsorted(res.time, t))
        x = np.array([res[name][k] for name in c.state_names])
        jac = np.zeros((c.n_states, c.n_states))
        for i, j, v in zip(c.jac_rows, c.jac_cols, fns["jac"](res.time[k], x)):
            jac[i, j] = v
        ev = np.linalg.eigvals(jac)
        ev = ev[(ev.imag > 0) & (np.abs(ev) > 2 * np.pi * 1e3)]
        ev = ev[np.argsort(-np.abs(ev))]
        print(f"   t = {res.time[k]:.3f}: " + "; ".join(
            f"{abs(e) / 2 / np.pi:.0f} Hz, zeta {-e.real / abs(e):.3f}, "
            f"{np.degrees(np.arctan2(e.imag, -e.real)):.1f} deg" for e in ev))


def vibration(m, window):
    dt = 2e-6
    times = np.arange(window / 2, window, dt)
    res = m.simulate(progress=False, stop=window, method="DOPRI5", tolerance=1e-9,
                     times=times)
    print(f"2. forced vibration over [{window / 2:g}, {window:g}] s (DOPRI5 at 1e-9, every "
          "2 us): the largest line above 1 kHz")
    for name in SPEEDS:
        x = np.asarray(res[name])
        amp = np.abs(np.fft.rfft(x - x.mean())) * 2 / len(x)
        freq = np.fft.rfftfreq(len(x), dt)
        hi = freq > 1e3
        i = np.argmax(np.where(hi, amp, 0.0))
        print(f"   {name:24s} {freq[i]:6.0f} Hz  amplitude {amp[i]:.2e}  mean |x| "
              f"{np.mean(np.abs(x)):.3g}")


def steps(m, window):
    from compiler.runtime import cvode

    print(f"3. steps over [0, {window:g}] s (output every 1 ms; in process; s: CPU seconds)")
    print(f"   {'tolerance':>9s} {'DOPRI5 steps':>13s} {'rhs':>8s} {'s':>6s}  "
          f"{'CVODE steps':>12s} {'rhs':>8s} {'s':>6s}")
    counters, seen = {}, cvode.CVodeSolver.run
    rates = []

    def run_and_keep(self, *a, **k):
        status = seen(self, *a, **k)
        counters.update(self.counters())
        return status

    for tol in TOLERANCES:
        row = []
        for method in ("DOPRI5", "CVODE"):
            if method == "CVODE":
                cvode.CVodeSolver.run = run_and_keep
            t = time.process_time()
            res = m.simulate(progress=False, stop=window, method=method, interval=1e-3,
                             tolerance=tol)
            row.append((res.stats.steps, res.stats.rhs_calls, time.process_time() - t))
            cvode.CVodeSolver.run = seen
        (ds, dr, dw), (cs, cr, cw) = row
        rates.append((tol, ds / window, dw / ds))
        print(f"   {tol:9.0e} {ds:13d} {dr:8d} {dw:6.2f}  {cs:12d} {cr:8d} {cw:6.2f}")
        if tol == 1e-6:
            cv = dict(counters)
    print("   CVODE's counters at 1e-6: " + ", ".join(f"{k} {v}" for k, v in cv.items()))
    print("4. real-time factor at each tolerance's DOPRI5 step rate and CPU cost per step")
    for tol, rate, per in rates:
        print(f"   {tol:9.0e}: {rate:8.0f} steps/s x {per * 1e6:.2f} us = "
              f"{1 / (rate * per):.1f}x real time")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", type=float, default=0.5, help="simulated seconds (< 1.19)")
    args = ap.parse_args()
    m = load()
    m.simulate(progress=False, stop=0.01, method="CVODE")  # warm: libraries, driver
    modes(m, args.window)
    vibration(m, args.window)
    steps(m, args.window)


if __name__ == "__main__":
    main()
