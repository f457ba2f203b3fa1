"""Runs of the mode-transition scenario: (case, strategy) on one compiled model, CSV per run.

The compiled model is compiled once; every run changes parameters only (strategy, j_set, the
case's mass, slope, controller TI damping and estimation errors), so nothing is recompiled.
`simulate` is compiler.runtime.simulate with its default method, auto (the native DOPRI5, on
the C back end or numba: on the nominal case it gave the maximum jerk of scipy's DOP853 within
2e-5 m/s^3, in a third of its wall time; LSODA without a native back end).
"""
from __future__ import annotations

import math
import os
import sys
import time as _time
from dataclasses import dataclass, field

import numpy as np

from . import cases as C
from .metrics import ARMS_WINDOW, RunMetrics, run_metrics

METHOD = None  # the runtime's default (auto: native DOPRI5, else LSODA)
TOLERANCE = 1e-6
INTERVAL = 1e-3

# Signals written to each run's CSV (glob patterns over the result names).
CSV_SIGNALS = (
    "plant.jerk", "plant.acc", "plant.v", "plant.w_eng", "plant.w_ring", "plant.w_MG1",
    "plant.w_MG2", "plant.tau_TI", "plant.mg1.tau", "plant.mg2.tau", "plant.engine.tau",
    "plant.tds.tau", "plant.brakeB1.tau", "plant.pB1", "plant.throttle", "plant.ignition",
    "dccs.sup.stage", "dccs.tauMG1_ref", "dccs.tauMG2_ref", "dccs.dist.U1", "dccs.dist.U2",
    "dccs.tcrl.Y1", "dccs.tcrl.Y2", "dccs.tcrl.lo1", "dccs.tcrl.hi1", "dccs.tcrl.lo2",
    "dccs.tcrl.hi2", "dccs.tcrl.j_est", "dccs.adfc.dT1", "dccs.adfc.dT2", "dccs.sum.A1", "dccs.sum.A2",
    "dccs.dste.T_TI_hat", "dccs.dste.T_S_hat", "dccs.kf.T_S_hat", "dccs.wso.w_B", "dccs.ems.w_ref",
    "dccs.ems.T_eng_des", "dccs.est.T_c_hat",
)


@dataclass(frozen=True)
class RunSpec:
    case: C.Case
    strategy: int
    j_set: float = 7.0
    overrides: tuple = ()  # ((name, value), ...): `pshev mt --param`, applied after the case
    tag: str = ""  # added to the label (sweeps)

    @property
    def label(self) -> str:
        return f"{self.case.name}{self.tag}_{C.STRATEGIES[self.strategy]}"

    @property
    def t_mt(self) -> float:
        return float(dict(self.overrides).get("t_MT", self.case.params.get("t_MT", C.T_MT)))


@dataclass
class Run:
    spec: RunSpec
    result: object  # compiler.runtime.Result
    metrics: RunMetrics
    wall: float  # s, without the one-time native compilation (extra['native compilation'])
    simulated: float  # s
    extra: dict = field(default_factory=dict)

    def signal(self, name: str) -> np.ndarray:
        return self.result[name]


def scenario_params(spec: RunSpec, prefix: str = "") -> dict:
    """Parameter overrides for compiler.runtime.simulate (names of ModeTransition)."""
    params = {**C.run_params(spec.case, spec.strategy, spec.j_set), **dict(spec.overrides)}
    return {prefix + k: float(v) for k, v in params.items()}


def run_one(compiled, spec: RunSpec, start=None, stop=None, t_from: float | None = None,
            arms_window: float = ARMS_WINDOW, method: str | None = METHOD) -> Run:
    """Simulate one (case, strategy) and compute its metrics."""
    from compiler.runtime import simulate

    params = scenario_params(spec)
    if start is not None:  # the controller samples from the start on (t_start, docs/mt.md)
        params["t_start"] = float(start)
    t0 = _time.perf_counter()
    res = simulate(compiled, start=start, stop=stop, interval=INTERVAL, tolerance=TOLERANCE,
                   method=method, params=params, progress=False)
    compile_wall = res.stats.wall.get("native load", 0.0)  # the first run of the model only
    wall = _time.perf_counter() - t0 - compile_wall
    t_from = spec.t_mt if t_from is None else t_from
    m = run_metrics(res.time, res["plant.jerk"], res["plant.acc"], t_from, arms_window)
    return Run(spec, res, m, wall, float(res.time[-1] - res.time[0]),
               extra={"native compilation": compile_wall})


def run_all(compiled, specs, progress=None, **options) -> list[Run]:
    """Run the specs in order; a tqdm bar on stderr when it is a terminal (progress=None)."""
    if progress is None:
        progress = bool(getattr(sys.stderr, "isatty", lambda: False)())
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(specs), desc="pshev mt", unit="run", file=sys.stderr, leave=False)
    out = []
    try:
        for spec in specs:
            if bar is not None:
                bar.set_postfix_str(spec.label)
            out.append(run_one(compiled, spec, **options))
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return out


def write_csv(run: Run, out_dir: str) -> str:
    """One CSV per run: time and the signals of CSV_SIGNALS that the result holds."""
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, f"{run.spec.label}.csv")
    names = [n for n in CSV_SIGNALS if n in run.result]
    run.result.to_csv(path, names)
    return path


def default_specs(case_names, strategies, j_set: float, seed: int = 0,
                  overrides=()) -> list[RunSpec]:
    """Specs for the chosen cases ('nominal', 'case1'..'case3', 'v20', 'v50', 'dste_a',
    'dste_b'); `overrides` (name, value) pairs reach every run."""
    table = {c.name: c for c in [C.NOMINAL, *C.table3_cases(seed), *C.speed_cases(),
                                 *C.dste_cases()]}
    over = dict(overrides)
    j = float(over.pop("j_set", j_set))
    return [RunSpec(table[name], s, j, tuple(over.items())) for name in case_names
            for s in strategies]


def jset_specs(strategies, values=C.JSET_SWEEP, overrides=()) -> list[RunSpec]:
    """The nominal case at each preset jerk of the sweep."""
    over = tuple((k, v) for k, v in overrides if k != "j_set")
    return [RunSpec(C.NOMINAL, s, float(j), over, tag=f"_j{j:g}") for j in values
            for s in strategies]


def realtime_factor(runs) -> float:
    """Simulated seconds of one case over the wall time of all its runs together (> 1:
    faster than real time)."""
    wall = sum(r.wall for r in runs)
    return runs[0].simulated / wall if wall > 0 else math.inf


# DSTE gains of the gain sweep (L*G, 1/s): the committed gain's direction scaled (every one
# LMI-feasible) and, last, the gain of the paper's criterion (60) (L*G = 2e7).
GAIN_SWEEP_LG = (250.0, 1000.0, 4000.0, 16000.0, 64000.0)
PAPER_GAIN = (-67.76280894302181, -18.028739301666462)


def gain_specs(base_gain, K_R_values=(None, 0.5), overrides=()) -> list[RunSpec]:
    """The Fig 16(a) case under TCRL-ADFC at each DSTE gain of the sweep, with the calibrated
    K_R (None) and with the ring channel on (K_R = 0.5), where the estimate drives the motors."""
    l1, l2, lg = base_gain[:3]
    gains = [(l1 * g / lg, l2 * g / lg) for g in GAIN_SWEEP_LG] + [PAPER_GAIN]
    case = next(c for c in C.dste_cases() if c.name == "dste_a")
    specs = []
    for k in K_R_values:
        for g in gains:
            over = dict(overrides)
            over.update({"dccs.dste.gain.l1": g[0], "dccs.dste.gain.l2": g[1]})
            if k is not None:
                over["dccs.K_R"] = k
            tag = f"_L{abs(g[0]):.3g}" + ("" if k is None else f"_KR{k:g}")
            specs.append(RunSpec(case, 3, 7.0, tuple(over.items()), tag=tag))
    return specs
