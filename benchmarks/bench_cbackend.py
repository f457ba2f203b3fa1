"""The C back end against the numba back end (and rumoca where it runs): whole processes.

    python benchmarks/bench_cbackend.py [--runs 5] [--no-cold] [--models First PlantMT ...]

1. Warm cache: the wall time and peak memory (max RSS) of a whole `pshev simulate MODEL --out
   X.csv --quiet` process, with `--backend c` (its events in C, and with PSHEV_EVENTS=python
   in hybrid.py: the variant c-py) and `--backend numba` (and, for the flat
   drivetrain, a whole rumoca process that simulates it and writes a CSV), median over
   --runs paired runs; the ratios come from the same run.
2. Cold compile (an empty cache): `pshev simulate` of the plant (examples/plant_mt.pshev) and
   of Examples.First, split into our compile (flatten .. codegen) and the C build.
3. What numba costs before it runs anything: `import numba` in a fresh process, and the
   "native load" phase (numba: import and load the cached machine code; C: load the library).
Numbers depend on the machine's load: compare the ratios, not the seconds.

The children run with their bytecode cached (PYTHONPYCACHEPREFIX in the temporary folder,
PYTHONDONTWRITEBYTECODE dropped), as an installed package runs: where the environment forbids
.pyc files (this machine sets PYTHONDONTWRITEBYTECODE=1), every process would compile pshev's
~40 modules from source, ~0.09 s of each run. `--no-bytecode` keeps the environment as it is.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = {
    "First": ["Examples.First"],
    "CoupledClutches": ["Examples.CoupledClutches"],
    "SampledDrivetrain": [str(ROOT / "benchmarks" / "models" / "sampled_drivetrain.pshev")],
    "FlatDrivetrain": [str(ROOT / "benchmarks" / "models" / "flat_drivetrain.pshev")],
    "PlantMT": [str(ROOT / "examples" / "plant_mt.pshev")],
}
RUMOCA = {  # models rumoca runs: (file, class, stop, interval)
    "FlatDrivetrain": (ROOT / "benchmarks" / "models" / "flat_drivetrain.pshev",
                       "FlatDrivetrain", 6.0, 1e-3),
}
RUMOCA_CODE = """
import csv, sys
import rumoca as rm
path, name, stop, dt, out = sys.argv[1:]
r = rm.Session().loads(open(path).read(), model=name).simulate(
    t=(0.0, float(stop)), dt=float(dt), config=rm.SimConfig(rtol=1e-6, atol=1e-6))
names = [n for n in ("phi1", "w1", "phi2", "w2", "tau", "shaft")]
with open(out, "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["time"] + names)
    cols = [list(r.time)] + [list(r[n]) for n in names]
    w.writerows(zip(*cols))
"""


def run(argv, env) -> tuple[float, float]:
    """(wall seconds, peak RSS in MB) of one child process."""
    t = time.perf_counter()
    p = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t
    err = p.stderr.read().decode()
    p.stderr.close()
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed:\n{err[-2000:]}")
    return wall, usage.ru_maxrss / 1024.0


def pshev(target, backend, out, extra=()) -> list:
    return [sys.executable, "-m", "pshev_dsl", "simulate", *target, "--backend", backend,
            "--out", out, "--quiet", *extra]


VARIANTS = {  # name -> (back end, environment): "c-py" keeps the event loop in Python
    "c": ("c", {}), "c-py": ("c", {"PSHEV_EVENTS": "python"}), "numba": ("numba", {}),
}


def warm(models, runs, env, tmp, variants=("c", "c-py", "numba")) -> None:
    print(f"1. warm cache, whole process, median of {runs} paired runs (seconds, peak MB); "
          f"ratios to {variants[0]}")
    head = " ".join(f"{v + ' s':>8s} {v + ' MB':>9s}" for v in variants)
    print(f"{'model':20s} {head} " + " ".join(f"{v + '/' + variants[0]:>10s}"
                                              for v in variants[1:])
          + f" {'rumoca s':>9s} {variants[0] + '/rumoca':>10s}")
    for name in models:
        target, out = MODELS[name], str(Path(tmp) / f"{name}.csv")
        for v in variants:  # fill the caches
            backend, extra = VARIANTS[v]
            run(pshev(target, backend, out), dict(env, **extra))
        rows = {v: [] for v in (*variants, "rumoca")}
        for _ in range(runs):
            for v in variants:
                backend, extra = VARIANTS[v]
                rows[v].append(run(pshev(target, backend, out), dict(env, **extra)))
            if name in RUMOCA:
                path, cls, stop, dt = RUMOCA[name]
                rows["rumoca"].append(run([sys.executable, "-c", RUMOCA_CODE, str(path), cls,
                                           str(stop), str(dt), out], env))
        med = {k: (statistics.median(w for w, _ in v), max(m for _, m in v))
               for k, v in rows.items() if v}
        rum, first = med.get("rumoca"), med[variants[0]][0]
        cells = " ".join(f"{med[v][0]:8.3f} {med[v][1]:9.0f}" for v in variants)
        ratios = " ".join(f"{med[v][0] / first:10.2f}" for v in variants[1:])
        print(f"{name:20s} {cells} {ratios} "
              + (f"{rum[0]:9.3f} {first / rum[0]:10.2f}" if rum else f"{'-':>9s} {'-':>10s}"))


def cold(env, tmp) -> None:
    print("2. cold compile (an empty cache): our compile, the C build, the whole process")
    for name in ("First", "PlantMT"):
        for backend in ("c", "numba"):
            cache = tempfile.mkdtemp(dir=tmp, prefix=f"cold-{backend}-")
            e = dict(env, PSHEV_CACHE=cache)
            t = time.perf_counter()
            done = subprocess.run(pshev(MODELS[name], backend, str(Path(tmp) / "c.csv"),
                                        ["--stats"]), env=e, capture_output=True, text=True,
                                  check=True)
            wall = time.perf_counter() - t
            stats = dict(line.split(": ", 1) for line in done.stderr.splitlines()
                         if ": " in line)
            comp = stats.get("compile", "?").split(" s")[0]
            load = stats.get("wall time native load", "?").split(" s")[0]
            print(f"  {name:10s} {backend:6s} compile {comp:>7s} s   native build+load "
                  f"{load:>7s} s   whole process {wall:6.2f} s")


def numba_cost(env) -> None:
    print("3. numba's own cost")
    code = "import time; t = time.perf_counter(); import numba; print(time.perf_counter() - t)"
    times = [float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                  text=True, check=True).stdout) for _ in range(3)]
    print(f"  import numba (fresh process, median of 3): {statistics.median(times):.3f} s")
    for backend in ("c", "numba"):
        done = subprocess.run(pshev(MODELS["First"], backend, os.devnull, ["--stats"]),
                              env=env, capture_output=True, text=True, check=True)
        load = [l for l in done.stderr.splitlines() if l.startswith("wall time native load")]
        print(f"  First, {backend:5s}: {load[0] if load else '?'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--no-cold", action="store_true")
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=list(MODELS))
    ap.add_argument("--variants", nargs="+", default=["c", "c-py", "numba"],
                    choices=list(VARIANTS), help="c: the C back end; c-py: the same with "
                    "PSHEV_EVENTS=python (events in hybrid.py); numba")
    ap.add_argument("--no-bytecode", action="store_true",
                    help="keep PYTHONDONTWRITEBYTECODE as the environment has it")
    args = ap.parse_args()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.TemporaryDirectory(prefix="pshev-bench-c-") as tmp:
        if not args.no_bytecode:
            env.pop("PYTHONDONTWRITEBYTECODE", None)
            env["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pyc")
        env.setdefault("PSHEV_CACHE", str(Path(tmp) / "cache"))
        warm(args.models, args.runs, env, tmp, tuple(args.variants))
        if not args.no_cold:
            cold(env, tmp)
        numba_cost(env)


if __name__ == "__main__":
    main()
