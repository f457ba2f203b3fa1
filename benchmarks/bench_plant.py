"""Compile and simulation speed of PSHEV.Plant on the 6 s MT example, ideal lever and compliant gearset.

    python benchmarks/bench_plant.py [--stop 6] [--compliant-stop 6] [--methods LSODA DOPRI5]

For examples/plant_mt.pshev (PlantMT: the plant with the ideal lever) and the same run with
plant(compliantGears=true) (the compliant planetary of seed eq 3-8), prints the cold compile
time per phase (parse+flatten, DAE, structure, code generation, in this process with an empty
cache), the cached load time (a fresh process loading the compiled model from the disk cache,
and whether it imported sympy), and the simulation wall time with steps, right-hand-side
calls, Jacobian evaluations, events and the real-time factor (simulated / wall seconds).
Targets (issue 4): cold compile < 5 s, cached < 0.3 s, ideal lever >= 20x real time,
compliant >= 1x real time.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
EXAMPLE = ROOT / "examples" / "plant_mt.pshev"
COMPLIANT = """
model PlantMTCompliant "PlantMT with the compliant Ravigneaux gearset"
  extends PlantMT(plant(compliantGears=true));
end PlantMTCompliant;
"""


def timed(f):
    t = time.perf_counter()
    out = f()
    return out, time.perf_counter() - t


def compile_phases(target, model):
    from pshev_dsl import api

    m = api.load(target, model=model)
    phases = {}
    _, phases["flatten"] = timed(m.flat)
    _, phases["dae"] = timed(m.dae)
    _, phases["structure"] = timed(m.causal)
    _, phases["codegen"] = timed(lambda: m.compiled(use_cache=True))
    return m, phases


def cached_load(target, model, cache_dir):
    """Seconds for a fresh process to load the compiled model from the cache; sympy imported?"""
    code = ("import time; t=time.perf_counter(); from pshev_dsl import api; "
            f"api.load({target!r}, model={model!r}).compiled(); "
            "import sys; print(time.perf_counter()-t, 'sympy' in sys.modules)")
    env = dict(os.environ, PSHEV_CACHE=cache_dir)
    best, sym = None, None
    for _ in range(3):
        out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                             capture_output=True, text=True).stdout.split()
        best = float(out[0]) if best is None else min(best, float(out[0]))
        sym = out[1] == "True"
    return best, sym


def simulate(m, stop, method):
    """(stats, wall seconds) of a run in this process after one to warm up (the first run
    of a native method compiles the model functions: its 'native load' is reported)."""
    first = m.simulate(start=0.0, stop=stop, interval=1e-3, tolerance=1e-6, method=method,
                       progress=False)
    res, wall = timed(lambda: m.simulate(start=0.0, stop=stop, interval=1e-3, tolerance=1e-6,
                                         method=method, progress=False))
    return res.stats, wall, first.stats.wall.get("native load", 0.0)


# peak resident memory of this process image (VmHWM: ru_maxrss would count the forking parent)
RSS = ("print([int(l.split()[1]) / 1024 for l in open('/proc/self/status') "
       "if l.startswith('VmHWM')][0])")


def fresh_run(target, model, stop, method, cache_dir):
    """(seconds, peak resident MB) of `pshev simulate`'s work in a fresh process with warm
    caches: imports, cache hits (compiled model, native functions), simulation."""
    code = ("import time; t=time.perf_counter(); from pshev_dsl import api; "
            f"api.load({target!r}, model={model!r}).simulate(start=0.0, stop={stop}, "
            f"interval=1e-3, tolerance=1e-6, method={method!r}, progress=False); "
            f"print(time.perf_counter()-t); {RSS}")
    env = dict(os.environ, PSHEV_CACHE=cache_dir)
    runs = [subprocess.run([sys.executable, "-c", code], env=env, check=True,
                           capture_output=True, text=True).stdout.split()[-2:]
            for _ in range(2)]
    return min(float(r[0]) for r in runs), max(float(r[1]) for r in runs)


def floor_rss(modules: str) -> float:
    """Peak resident MB of a process that only imports `modules` (the reference floor)."""
    out = subprocess.run([sys.executable, "-c", f"import {modules}; {RSS}"], check=True,
                         capture_output=True, text=True).stdout.split()
    return float(out[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=6.0, help="simulated seconds, ideal lever")
    ap.add_argument("--compliant-stop", type=float, default=6.0,
                    help="simulated seconds, compliant gearset (0: skip)")
    ap.add_argument("--methods", nargs="+", default=["LSODA", "DOPRI5"],
                    help="integration methods to compare (default: scipy's LSODA and the "
                         "native DOPRI5)")
    args = ap.parse_args()
    cache = tempfile.mkdtemp(prefix="pshev-bench-plant-")
    os.environ["PSHEV_CACHE"] = cache
    tmp = Path(tempfile.mkdtemp(prefix="pshev-plant-")) / "plant_mt_compliant.pshev"
    tmp.write_text(EXAMPLE.read_text() + COMPLIANT)
    cases = [("ideal lever", str(EXAMPLE), "PlantMT", args.stop)]
    if args.compliant_stop > 0:
        cases.append(("compliant", str(tmp), "PlantMTCompliant", args.compliant_stop))
    print(f"{'case':<12}{'flatten':>9}{'dae':>8}{'struct':>8}{'codegen':>9}{'cold':>8}"
          f"{'cached':>8}  sympy on cache hit")
    sims = []
    for name, target, model, stop in cases:
        m, ph = compile_phases(target, model)
        cached, sym = cached_load(target, model, cache)
        print(f"{name:<12}{ph['flatten']:9.3f}{ph['dae']:8.3f}{ph['structure']:8.3f}"
              f"{ph['codegen']:9.3f}{sum(ph.values()):8.3f}{cached:8.3f}  {sym}", flush=True)
        for method in args.methods:
            st, wall, native = simulate(m, stop, method)
            fresh = fresh_run(target, model, stop, method, cache)
            sims.append((name, stop, st, wall, native, fresh))
    print("\nsimulation, rtol 1e-6, output every 1 ms (wall: a warm run in this process; "
          "compile: the first run's native compilation; fresh: a new process with warm "
          "caches, imports included, and its peak resident memory):")
    print(f"{'case':<12}{'sim s':>7}{'wall s':>9}{'x real':>8}{'steps':>9}{'rhs':>9}"
          f"{'jac':>7}{'events':>8}{'compile':>9}{'fresh':>8}{'RSS MB':>8}  method")
    for name, stop, st, wall, native, (fresh, rss) in sims:
        events = st.state_events + st.time_events
        print(f"{name:<12}{stop:7.1f}{wall:9.3f}{stop / wall:8.1f}{st.steps:9d}"
              f"{st.rhs_calls:9d}{st.jac_calls:7d}{events:8d}{native:9.2f}{fresh:8.2f}"
              f"{rss:8.0f}  {st.method}")
    print(f"reference floor, a process importing only numpy and scipy.integrate: "
          f"{floor_rss('numpy, scipy.integrate'):.0f} MB; numpy and numba: "
          f"{floor_rss('numpy, numba'):.0f} MB")


if __name__ == "__main__":
    main()
