"""`pshev tune-observer`: the DSTE observer gain by GA under the LMI restriction (seed eq 44-60)."""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass

from pshev_dsl.diagnostics import UsageError

NAME = "tune-observer"
HELP = "tune the drive-shaft torque observer gain L by genetic algorithm under the LMIs (58)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("problem")
    g.add_argument("--params", metavar="FILE.pshev",
                   help="read literal parameters (I_R, I_L, T_TI_nom, H11, ...) from a record")
    g.add_argument("--params-class", metavar="NAME",
                   help="the class of --params to read when the file has several")
    g.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set one parameter (repeatable; overrides --params)")
    k = g.add_mutually_exclusive_group()
    k.add_argument("--kappa2", type=float, metavar="K", help="error decay rate kappa_2 (1/s)")
    k.add_argument("--convergence-time", type=float, metavar="T",
                   help="time (s) for |e| to fall to --settle-fraction: kappa_2 = ln(1/f)/T")
    g.add_argument("--settle-fraction", type=float, default=0.02, metavar="F")
    g.add_argument("--kappa1-range", type=float, nargs=2, metavar=("LO", "HI"))
    g.add_argument("--l1-range", type=float, nargs=2, metavar=("LO", "HI"))
    g.add_argument("--l2-range", type=float, nargs=2, metavar=("LO", "HI"))
    a = parser.add_argument_group("genetic algorithm (MATLAB ga names in brackets)")
    a.add_argument("--population-size", type=int, default=20, help="[PopulationSize] per island")
    a.add_argument("--generations", type=int, default=100, help="[Generations]")
    a.add_argument("--stall-generations", type=int, default=50, help="[StallGenLimit]")
    a.add_argument("--function-tolerance", type=float, default=1e-6, help="[TolFun]")
    a.add_argument("--crossover-fraction", type=float, default=0.8, help="[CrossoverFraction]")
    a.add_argument("--elite-count", type=int, default=2, help="[EliteCount]")
    a.add_argument("--islands", type=int, default=1, help="number of subpopulations")
    a.add_argument("--migration-fraction", type=float, default=0.2, help="[MigrationFraction]")
    a.add_argument("--migration-interval", type=int, default=20, help="[MigrationInterval]")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--no-polish", action="store_true",
                   help="report the GA's best as is (no Nelder-Mead polish)")
    a.add_argument("--criterion", choices=["noise", "paper"], default="noise",
                   help="the GA's cost: noise (default) = e_lim(59)^2 plus the error variance "
                        "from the noise of the DSTE's inputs (the sensors' stated noise through "
                        "the DCCS's observers, compiler/tuning/dste_noise.py); paper = fitness "
                        "(60) as printed, |bound(57) - e_lim(59)|")
    o = parser.add_argument_group("output")
    o.add_argument("--json", action="store_true", help="print the result as JSON")
    o.add_argument("--write", metavar="FILE.pshev", help="write the gain as a record ObserverGain")
    o.add_argument("--write-estimator", metavar="FILE.pshev",
                   help="write the Kalman gains of the DCCS's motor and engine observers (the "
                        "record PSHEV.DCCS.EstimatorGains, from the sensors' stated noise)")
    o.add_argument("--write-driveline", metavar="FILE.pshev",
                   help="write the model and Kalman gain of the DCCS's drive-shaft Kalman filter "
                        "(the record PSHEV.DCCS.DrivelineGains, compiler/tuning/driveline.py)")
    o.add_argument("--plot", metavar="FILE.png", help="plot best and mean fitness (as Fig 15)")
    o.add_argument("--compare-paper", action="store_true",
                   help="also print the side-by-side table with the paper's results")
    o.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from compiler.tuning.observer import resolve_parameters

    params = resolve_parameters(_given_parameters(args))
    report = tune_and_report(params, args)
    if args.write:
        _write_record(args.write, report)
    if args.write_estimator:
        _write_text(args.write_estimator, "estimator")
    if args.write_driveline:
        _write_text(args.write_driveline, "driveline")
    if args.plot:
        plot_history(report.result.history, args.plot)
    print(json.dumps(report.as_json(), indent=2) if args.json else report.text())
    return 0


# ---------------------------------------------------------------- inputs
def _given_parameters(args) -> dict[str, float]:
    from compiler.tuning.observer import PARAMETERS, kappa2_from_convergence_time

    given: dict[str, float] = {}
    if args.params:
        given.update(read_parameter_file(args.params, args.params_class, PARAMETERS))
    for item in args.param:
        name, value = _name_value(item)
        given[name] = value
    if args.kappa2 is not None:
        given["kappa_2"] = args.kappa2
    elif args.convergence_time is not None:
        given["kappa_2"] = kappa2_from_convergence_time(args.convergence_time,
                                                        args.settle_fraction)
    return given


def _name_value(item: str) -> tuple[str, float]:
    name, sep, value = item.partition("=")
    try:
        if not sep or not name.strip():
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise UsageError(f"--param expects NAME=VALUE with a number, got '{item}'") from None


def read_parameter_file(path: str, class_name: str | None, known) -> dict[str, float]:
    """Literal values of the known parameter names declared in a .pshev class."""
    from compiler.tuning.params import literal_failures, literal_parameters
    from pshev_dsl.parser import parse_file

    try:
        stored = parse_file(path)
    except OSError as exc:
        raise UsageError(f"cannot read parameter file {path}: {exc.strerror}") from None
    bad = literal_failures(stored, class_name, known)
    if bad:
        name, span = bad[0]
        raise UsageError(f"parameter {name} must be a literal number or arithmetic of earlier "
                         "parameters to be read by tune-observer", span)
    values = literal_parameters(stored, class_name)
    return {n: v.value for n, v in values.items() if n in known}


# ---------------------------------------------------------------- the run
@dataclass(frozen=True)
class Report:
    params: object
    problem: object
    box: object
    options: object
    result: object
    iss: object
    comparison: str | None

    def text(self) -> str:
        return format_text(self)

    def as_json(self) -> dict:
        return report_json(self)


def tune_and_report(params, args) -> Report:
    from compiler.tuning.ga import GAOptions
    from compiler.tuning.iss import iss_summary
    from compiler.tuning.observer import build_problem, feasible_box, replace_box

    options = GAOptions(
        population_size=args.population_size, generations=args.generations,
        stall_generations=args.stall_generations, function_tolerance=args.function_tolerance,
        crossover_fraction=args.crossover_fraction, elite_count=args.elite_count,
        islands=args.islands, migration_fraction=args.migration_fraction,
        migration_interval=args.migration_interval, seed=args.seed, polish=not args.no_polish)
    options.validate()
    problem = build_problem(params)
    if getattr(args, "criterion", "paper") == "noise":
        import dataclasses

        from compiler.tuning.dste_noise import input_sigma

        problem = dataclasses.replace(problem, noise=input_sigma(params["I_R"]))
    box = replace_box(feasible_box(problem), kappa_1=args.kappa1_range, l1=args.l1_range,
                      l2=args.l2_range)
    result = _tune_with_progress(problem, box, options, args.quiet)
    ev = result.evaluation
    iss = iss_summary(problem, ev.kappa_1, ev.L)
    comparison = _comparison(params, problem, box, options, result) if args.compare_paper \
        else None
    return Report(params, problem, box, options, result, iss, comparison)


def _tune_with_progress(problem, box, options, quiet: bool):
    from compiler.tuning.ga import tune

    show = not quiet and sys.stderr.isatty()
    if not show:
        return tune(problem, box, options)
    from tqdm import tqdm

    with tqdm(total=options.generations, desc="GA", unit="gen", file=sys.stderr,
              leave=False) as bar:
        def step(_gen, best):
            bar.update(1)
            bar.set_postfix(best=f"{best:.3g}")
        return tune(problem, box, options, on_generation=step)


def _comparison(params, problem, box, options, result) -> str:
    from compiler.tuning.ga import tune
    from compiler.tuning.observer import build_problem, feasible_box, replace_box
    from compiler.tuning.paper import (PAPER_KAPPA_1, Column, format_table, implied_ring_inertia,
                                       paper_point_column, params_with_ring_inertia)

    fixed = tune(problem, replace_box(box, kappa_1=(PAPER_KAPPA_1, PAPER_KAPPA_1)), options)
    I_R = implied_ring_inertia(params)
    implied_params = params_with_ring_inertia(params, I_R)
    implied = build_problem(implied_params)
    implied_box = replace_box(feasible_box(implied), kappa_1=(PAPER_KAPPA_1, PAPER_KAPPA_1))
    fixed_implied = tune(implied, implied_box, options)
    columns = [
        paper_point_column("paper's kappa_1, L; our G", params),
        Column("ours: GA, kappa_1 free", problem, params["I_R"], result.evaluation),
        Column("ours: GA, kappa_1 = 25.45", problem, params["I_R"], fixed.evaluation),
        paper_point_column(f"paper's kappa_1, L; I_R = {I_R:.4g}", implied_params),
        Column(f"ours: GA, kappa_1 = 25.45; I_R = {I_R:.4g}", implied, I_R,
               fixed_implied.evaluation),
    ]
    return format_table(columns)


# ---------------------------------------------------------------- outputs
def format_text(r: Report) -> str:
    p, pr, ev, res, iss = r.params, r.problem, r.result.evaluation, r.result, r.iss
    T, i0 = pr.T_TI_nom, pr.i0
    lines = [
        "DSTE observer gain by genetic algorithm under the LMI restriction (seed eq (44)-(60))",
        "problem:",
        *[f"  {n} = {v:.6g} ({p.source(n)})" for n, v in p.values],
        f"  A = ({pr.A[0]:.6g}, {pr.A[1]:.6g}), B = ({pr.B[0]:.6g}, {pr.B[1]:.6g})",
        f"  largest feasible kappa_1 + kappa_2: G^T (H H^T)^-1 G / 4 = {pr.capacity:.6g} 1/s",
        "  box: " + ", ".join(f"{n} in [{lo:.6g}, {hi:.6g}]" for n, (lo, hi)
                              in zip(("kappa_1", "l1", "l2"), r.box.rows)),
        f"search: pygad GA, population {r.options.population_size} x {r.options.islands} "
        f"island(s), seed {r.options.seed}, {len(res.history) - 1} generations "
        f"(stop: {res.stop_reason}), {res.evaluations} evaluations, "
        f"polish: {'Nelder-Mead' if res.polished else 'off'}",
        "result:",
        f"  kappa_1 = {ev.kappa_1:.10g} 1/s",
        f"  L = (l1, l2) = ({ev.L[0]:.10g}, {ev.L[1]:.10g})",
        f"  L*G = {ev.LG:.10g} 1/s",
        f"  e_lim(inf), eq (59) = {ev.e_lim:.6g}",
        f"  bound on e(inf)^2, eq (57) = {ev.bound:.6g}",
        f"  {_criterion_name(r.problem)} = {ev.fitness:.3g} (GA's best before polish: "
        f"{res.ga_fitness:.3g})",
        f"  margins: (51) / 1st LMI: {ev.margin_51:.6g}; 2nd LMI min eigenvalue: "
        f"{ev.lmi2_min_eig:.6g}; Schur complement: {ev.schur_margin:.6g}",
        f"  drive-shaft torque error e_lim*T_TI_nom*i0 = {ev.e_lim * T * i0:.6g} N.m; "
        f"ISS bound sqrt((57))*T_TI_nom*i0 = {math.sqrt(ev.bound) * T * i0:.6g} N.m",
        f"  ISS check (worst constant omega, e0 = 1, {iss.horizon:.3g} s): "
        f"max(e^2 - bound (56)) = {iss.max_excess:.3g} "
        f"({'holds' if iss.max_excess <= 1e-12 else 'VIOLATED'}); "
        f"plant+observer vs (48): {iss.model_mismatch:.2g}",
        f"  discrete use: forward Euler of (46) needs a step below 2/(L*G) = "
        f"{2 / ev.LG:.3g} s; the exact update exp(-L*G*Ts) has no such limit",
        "history (generation, best, mean of feasible, feasible share):",
        *[f"  {h.generation:4d}  {h.best:.6g}  {h.mean:.6g}  {h.feasible_fraction:.2f}"
          for h in _sample(res.history)],
    ]
    if r.comparison:
        lines += ["comparison with the paper (section V.B):", r.comparison]
    return "\n".join(lines)


def _sample(history, n: int = 10):
    step = max(1, len(history) // n)
    picked = list(history[::step])
    if picked[-1] is not history[-1]:
        picked.append(history[-1])
    return picked


def report_json(r: Report) -> dict:
    ev, res = r.result.evaluation, r.result
    T, i0 = r.problem.T_TI_nom, r.problem.i0
    return _finite({
        "parameters": {n: {"value": v, "source": r.params.source(n)} for n, v in r.params.values},
        "problem": {"A": r.problem.A, "B": r.problem.B, "G": r.problem.G, "H": r.problem.H,
                    "kappa_2": r.problem.kappa_2, "omega_inf": r.problem.omega_inf,
                    "capacity": r.problem.capacity},
        "box": {"kappa_1": r.box.kappa_1, "l1": r.box.l1, "l2": r.box.l2},
        "options": asdict(r.options),
        "result": {**asdict(ev), "feasible": ev.feasible,
                   "torque_error": ev.e_lim * T * i0,
                   "iss_torque_bound": math.sqrt(ev.bound) * T * i0},
        "ga": {"x": res.ga_x, "fitness": res.ga_fitness, "stop_reason": res.stop_reason,
               "generations": len(res.history) - 1, "evaluations": res.evaluations,
               "polished": res.polished},
        "history": {"generation": [h.generation for h in res.history],
                    "best": [h.best for h in res.history],
                    "mean": [h.mean for h in res.history],
                    "feasible_fraction": [h.feasible_fraction for h in res.history]},
        "iss": asdict(r.iss),
        "compare_paper": r.comparison,
    })


def _finite(x):
    """JSON has no infinity: write None for non-finite numbers."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) or hasattr(x, "dtype"):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


def gain_record_text(r: Report) -> str:
    from compiler.tuning.params import gain_record

    ev, p = r.result.evaluation, r.params
    fields = [
        ("l1", ev.L[0], "s/rad", "DSTE gain on the ring-speed channel, eq (45)"),
        ("l2", ev.L[1], "s/rad", "DSTE gain on the point-B speed channel, eq (45)"),
        ("kappa_1", ev.kappa_1, "1/s", "Young's-inequality coefficient, eq (50)"),
        ("kappa_2", r.problem.kappa_2, "1/s", "error decay rate, eq (51)"),
        ("LG", ev.LG, "1/s", "L*G, the error pole of eq (48)"),
        ("e_lim", ev.e_lim, "", "static error bound for unit steps, eq (59)"),
        ("e_bound_sq", ev.bound, "", "ISS bound on e(inf)^2, eq (57)"),
        ("fitness", ev.fitness, "", _criterion_name(r.problem)),
        ("T_TI_nom", p["T_TI_nom"], "N.m", "nominal TI torque, z = T_TI/T_TI_nom"),
        ("I_R", p["I_R"], "kg.m2", "ring-side inertia of eq (34)"),
        ("I_L", p["I_L"], "kg.m2", "load inertia referred to the ring, eq (35)"),
        ("k_TI", p["k_TI"], "N.m/rad", "TI torsional stiffness, eq (36)"),
        ("C_TI", p["C_TI"], "N.m.s/rad", "TI torsional damping, eq (36)"),
        ("G1", r.problem.G[0], "rad/s2", "G[1] of eq (44)"),
        ("G2", r.problem.G[1], "rad/s2", "G[2] of eq (44)"),
    ]
    o = r.options
    comment = (f"Written by `pshev tune-observer` (seed {o.seed}, population {o.population_size}"
               f" x {o.islands}, generations {o.generations}); see docs/observer.md.\n"
               f"L*G = {ev.LG:.4g} 1/s: a forward-Euler update of eq (46) needs a step below "
               f"2/(L*G) = {2 / ev.LG:.3g} s;\nthe exact update eta *= exp(-L*G*Ts) has no "
               "such limit.")
    return gain_record(fields, "DSTE observer gain tuned by GA under the LMIs (58), seed eq (60)",
                       comment=comment)


def _criterion_name(problem) -> str:
    if problem.noise:
        return ("cost e_lim(59)^2 + var_noise (noise of the DSTE's inputs: "
                + ", ".join(f"{x:.3g}" for x in problem.noise) + ")")
    return "fitness F_GA, eq (60)"


def _write_text(path: str, module: str) -> None:
    """Write the record of compiler.tuning.<module> (estimator or driveline)."""
    import importlib

    text = importlib.import_module(f"compiler.tuning.{module}").record_text()
    try:
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror}") from None


def _write_record(path: str, r: Report) -> None:
    try:
        with open(path, "w", encoding="utf-8") as f:
            f.write(gain_record_text(r))
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror}") from None


def plot_history(history, path: str) -> None:
    """Best and mean fitness per generation, log scale (the seed's Fig 15)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gens = [h.generation for h in history]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.semilogy(gens, [_positive(h.best) for h in history], "k.-", label="best fitness")
    ax.semilogy(gens, [_positive(h.mean) for h in history], "b.", label="mean fitness")
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness F_GA, eq (60)")
    ax.set_title(f"GA under the LMIs (58): best {history[-1].best:.3g}, "
                 f"mean {history[-1].mean:.3g}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=120)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror}") from None
    finally:
        plt.close(fig)


def _positive(v: float) -> float:
    return max(v, 1e-300) if math.isfinite(v) else float("nan")
