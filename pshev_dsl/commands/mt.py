"""`pshev mt`: the EV -> ECVT mode-transition study of the seed paper (section V) with the DCCS."""
from __future__ import annotations

import argparse
import json

from pshev_dsl import outputs
from pshev_dsl.diagnostics import PshevError, UsageError

NAME = "mt"
HELP = "run the mode-transition study (BC, TCRL, TCRL-ADFC): Table 4 analogue, CSV, figures"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--case", default="nominal",
                        help="nominal (default), 1, 2, 3 (the Table 3 cases) or all")
    parser.add_argument("--strategy", default="all",
                        help="BC, TCRL, TCRL-ADFC or all (default)")
    parser.add_argument("--jset", type=float, default=7.0, help="preset jerk j_set (m/s^3)")
    parser.add_argument("--dste", action="store_true",
                        help="also run the observer check of Fig 16 (m = 1530 kg flat, "
                             "m = 2000 kg on 9 %%)")
    parser.add_argument("--all", action="store_true",
                        help="everything: nominal and Table 3 cases, all strategies, Fig 16")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random road slopes")
    parser.add_argument("--plant", default="ideal", choices=["ideal", "compliant"],
                        help="the ideal lever (default) or the compliant planetary of eq (3)-(8)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="a scenario parameter for every run (repeatable): v_kmh, t_MT, "
                             "j_set, persons, slope, noise_seed, noise (0 = ideal sensors), or "
                             "any other parameter of PSHEV.Scenarios.ModeTransition")
    parser.add_argument("--speeds", action="store_true",
                        help="also run the nominal case at 20 and 50 km/h")
    parser.add_argument("--gain-sweep", action="store_true",
                        help="the Fig 16(a) case at DSTE gains L*G = 250 ... 64000 1/s and the "
                             "paper criterion's 2e7: DSTE error and jerk against the gain")
    parser.add_argument("--jset-sweep", action="store_true",
                        help="the nominal case at j_set = 3, 5, 7, 10, 15 m/s^3 (TCRL, TCRL-ADFC): "
                             "|jerk| max and MT duration against the preset")
    parser.add_argument("--out", default="mt_out", help="folder for the CSV files and figures")
    parser.add_argument("--no-figures", action="store_true", help="write no PNG figures")
    parser.add_argument("--arms-window", type=float, default=1.0,
                        help="integration time of the A_RMS running RMS (s)")
    parser.add_argument("--start", type=float, help="start time (default 3.0 s)")
    parser.add_argument("--stop", type=float, help="stop time (default 5.5 s)")
    parser.add_argument("--method", default=None,
                        help="integration method (default: auto, the native DOPRI5 with the "
                             "events in C, or numba's without a C compiler, else LSODA; where "
                             "DOPRI5 detects stiffness, CVODE if a short trial of it is cheaper, "
                             "which it is not on the compliant plant: docs/mt.md)")
    parser.add_argument("--json", action="store_true", help="print the table as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    from pshev_dsl.commands.mt_montecarlo import add_arguments as monte_carlo_arguments
    monte_carlo_arguments(parser)
    from pshev_dsl.cli import progress_option
    progress_option(parser)


def run(args) -> int:
    from compiler.mt import cases as C
    from compiler.mt import report, study

    _selection(args, C)  # unknown cases or strategies fail before the compile
    if args.monte_carlo is not None:
        from pshev_dsl.commands.mt_montecarlo import check_options
        check_options(args)
    overrides = _overrides(args.param)
    _check_numbers(args)
    outputs.folder(args.out)  # before the study, which takes a while
    compiled = _compiled(C.MODELS[args.plant])
    _check_names(compiled, overrides)
    _check_values(dict(overrides), args, compiled)
    if args.monte_carlo is not None:  # the Table 3 Monte Carlo on Dask
        from pshev_dsl.commands.mt_montecarlo import run_monte_carlo
        return run_monte_carlo(args, compiled, overrides)
    gain = _committed_gain(compiled)
    every = study.run_all(compiled, _specs(args, overrides, gain),
                          progress=False if args.quiet else None,
                          start=args.start, stop=args.stop, arms_window=args.arms_window,
                          method=args.method)
    runs = [r for r in every if not r.spec.tag]
    sweep = [r for r in every if r.spec.tag.startswith("_j")]
    gains = [r for r in every if r.spec.tag.startswith("_L")]
    checks = _checks(runs)
    gain_rows = _gain_rows(gains, gain[3:])
    with outputs.writing(args.out):
        csvs = [study.write_csv(r, args.out) for r in every]
        figures = [] if args.no_figures else _figures(runs, args.out, sweep, gain_rows)
    if args.json:
        doc = report.as_json(runs, args.jset, args.arms_window)
        doc.update(checks=checks, jset_sweep=_sweep_rows(sweep), plant=args.plant,
                   gain_sweep=gain_rows, params=dict(overrides),
                   files={"csv": csvs, "figures": figures})
        print(json.dumps(doc, indent=2, default=float))
        return 0
    print(report.text(runs, args.jset, args.arms_window))
    print()
    for line in (_check_lines(checks) + _sweep_lines(_sweep_rows(sweep))
                 + _gain_lines(gain_rows)):
        print(line)
    print(_speed_line(runs or every, C, study))
    print(f"wrote {len(csvs)} CSV file(s) and {len(figures)} figure(s) to {args.out}/")
    return 0


def _specs(args, overrides, gain) -> list:
    """The runs the options ask for: cases x strategies, then Fig 16 and the sweeps."""
    from compiler.mt import cases as C
    from compiler.mt import study

    strategies, case_names, dste = _selection(args, C)
    if args.speeds or args.all:
        case_names += ["v20", "v50"]
    specs = study.default_specs(case_names, strategies, args.jset, args.seed, overrides)
    if dste:  # the observer check of Fig 16 runs with the full DCCS
        specs += study.default_specs(["dste_a", "dste_b"], [3], args.jset, args.seed, overrides)
    if args.jset_sweep:
        specs += study.jset_specs([2, 3], overrides=overrides)
    if args.gain_sweep:
        specs += study.gain_specs(gain, overrides=overrides)
    return specs


def _selection(args, C):
    if args.all:
        return [1, 2, 3], ["nominal", "case1", "case2", "case3"], True
    if args.strategy == "all":
        strategies = [1, 2, 3]
    elif args.strategy in C.STRATEGY_IDS:
        strategies = [C.STRATEGY_IDS[args.strategy]]
    else:
        raise UsageError(f"unknown strategy '{args.strategy}' (BC, TCRL, TCRL-ADFC or all)")
    table = {"nominal": ["nominal"], "1": ["case1"], "2": ["case2"], "3": ["case3"],
             "all": ["nominal", "case1", "case2", "case3"]}
    if args.case not in table:
        raise UsageError(f"unknown case '{args.case}' (nominal, 1, 2, 3 or all)")
    return strategies, list(table[args.case]), args.dste


def _check_numbers(args):
    if not args.jset > 0:
        raise UsageError(f"--jset must be positive (got {args.jset:g})")
    if not args.arms_window > 0:
        raise UsageError(f"--arms-window must be positive (got {args.arms_window:g})")
    if args.start is not None and args.stop is not None and args.stop <= args.start:
        raise UsageError("--stop must be after --start")


def _overrides(items) -> tuple:
    """`--param NAME=VALUE` items as ((name, value), ...), parsed as `pshev simulate` does."""
    from pshev_dsl.cli import _param

    return tuple(dict(_param(item) for item in items).items())


def _check_names(compiled, overrides) -> None:
    known = set(compiled.parameter_names)
    for name, _ in overrides:
        if name not in known:
            raise UsageError(f"--param {name}: no such parameter of the scenario (try v_kmh, "
                             "t_MT, j_set, persons, slope, noise_seed, noise)")


def _check_values(over: dict, args, compiled) -> None:
    """Every --param value is a finite number within the min/max the scenario declares for
    it (j_set > 0, noise >= 0, strategy 1-3, ...), and the MT request falls inside the run
    (its metrics are taken from the request on)."""
    import math

    for name, value in over.items():
        if not math.isfinite(float(value)):
            raise UsageError(f"--param {name}: {value} is not a finite number")
    from compiler.runtime.parameters import resolve_parameters

    try:
        resolve_parameters(compiled, over)
    except PshevError as err:
        raise UsageError(f"--param: {err.message}") from None
    experiment = compiled.experiment
    start = experiment[0] if args.start is None else args.start
    stop = experiment[1] if args.stop is None else args.stop
    from compiler.mt.cases import T_MT

    t_mt = float(over.get("t_MT", T_MT))
    if not start <= t_mt < stop:
        raise UsageError(f"the MT request t_MT = {t_mt:g} s must lie in the run "
                         f"[{start:g}, {stop:g}) s (--param t_MT, --start, --stop)")


def _compiled(model):
    from pshev_dsl import api

    return api.load(model).compiled()


def _checks(runs) -> dict:
    """The observer check (Fig 16) and the jerk spectrum (Fig 25) where the runs allow."""
    from compiler.mt import cases as C
    from compiler.mt.metrics import (early_firing_window, firing_frequency, observer_check,
                                     spectrum)

    out = {}
    for r in runs:
        res = r.result
        if r.spec.case.name.startswith("dste"):
            chk = observer_check(res.time, res["dccs.dste.T_S_hat"], 4.044 * res["plant.tau_TI"],
                                 C.T_MT)
            kf = observer_check(res.time, res["dccs.kf.T_S_hat"], 4.044 * res["plant.tau_TI"],
                                C.T_MT)
            r.extra["dste"], r.extra["kf"] = chk, kf
            out[r.spec.label] = {"dste_max_error": chk.max_error, "max_torque": chk.max_torque,
                                 "share": chk.share, "kf_max_error": kf.max_error,
                                 "kf_share": kf.share}
        if r.spec.case.name == "nominal":
            try:
                window = early_firing_window(res.time, res["dccs.ems.w_ref"], C.SPECTRUM_DELAY,
                                             C.SPECTRUM_LENGTH)
            except ValueError:
                continue
            sp = spectrum(res.time, res["plant.jerk"], *window)
            fire = firing_frequency(res.time, res["plant.w_eng"], *window)
            r.extra["spectrum_window"] = window
            out.setdefault(r.spec.label, {}).update(
                {"spectrum_window": window, "spectrum_peak": sp.peak_frequency,
                 "firing_frequency": fire})
    return out


def _committed_gain(compiled) -> tuple:
    """(l1, l2, L*G, G1, G2) of the DSTE gain the compiled scenario carries."""
    values = dict(zip(compiled.parameter_names, compiled.parameters()))
    g = [float(values[f"dccs.dste.gain.{n}"]) for n in ("l1", "l2", "G1", "G2")]
    return (g[0], g[1], g[0] * g[2] + g[1] * g[3], g[2], g[3])


def _gain_rows(gains, G) -> list[dict]:
    from compiler.mt.metrics import observer_check

    rows = []
    for r in gains:
        over = dict(r.spec.overrides)
        chk = observer_check(r.result.time, r.result["dccs.dste.T_S_hat"],
                             4.044 * r.result["plant.tau_TI"], r.spec.t_mt)
        rows.append({"LG": over["dccs.dste.gain.l1"] * G[0] + over["dccs.dste.gain.l2"] * G[1],
                     "K_R": over.get("dccs.K_R"), "dste_share": chk.share,
                     "jerk_max": r.metrics.jerk_max})
    return rows


def _gain_lines(rows) -> list[str]:
    if not rows:
        return []
    lines = ["DSTE gain sweep (Fig 16(a) case, TCRL-ADFC): L*G, K_R, max DSTE error, |jerk| max"]
    for r in rows:
        kr = "cal" if r["K_R"] is None else f"{r['K_R']:g}"
        lines.append(f"  {r['LG']:10.4g} 1/s  K_R {kr:5s} {100 * r['dste_share']:7.2f} %  "
                     f"{r['jerk_max']:7.2f} m/s^3")
    return lines


def _sweep_rows(sweep) -> list[dict]:
    from compiler.mt import cases as C
    from compiler.mt.metrics import mt_duration

    return [{"strategy": C.STRATEGIES[r.spec.strategy], "j_set": r.spec.j_set,
             "jerk_max": r.metrics.jerk_max,
             "mt_duration": mt_duration(r.result.time, r.result["plant.w_eng"], r.spec.t_mt)}
            for r in sweep]


def _sweep_lines(rows) -> list[str]:
    if not rows:
        return []
    lines = ["j_set sweep (nominal): strategy, j_set, |jerk| max, MT duration (request to 98 % "
             "of 1200 rpm)"]
    for r in rows:
        lines.append(f"  {r['strategy']:10s} {r['j_set']:5.1f} {r['jerk_max']:8.2f} m/s^3 "
                     f"{r['mt_duration']:7.3f} s")
    return lines


def _check_lines(checks):
    lines = []
    for label, c in checks.items():
        if "spectrum_peak" in c:
            w0, w1 = c["spectrum_window"]
            lines.append(f"{label}: jerk spectrum {w0:.3f}-{w1:.3f} s (early firing) peaks at "
                         f"{c['spectrum_peak']:.1f} Hz; firing frequency (2 per revolution) "
                         f"{c['firing_frequency']:.1f} Hz (paper, Fig 25, 4.1-4.3 s: 40 Hz)")
        if "share" in c:
            lines.append(f"{label}: DSTE max error {c['dste_max_error']:.2f} N.m = "
                         f"{100 * c['share']:.2f} % of the max drive-shaft torque "
                         f"{c['max_torque']:.1f} N.m (paper: under 3 %)")
            lines.append(f"{label}: drive-shaft Kalman filter max error {c['kf_max_error']:.2f} "
                         f"N.m = {100 * c['kf_share']:.2f} % (target: under 3 %)")
    return lines


def _speed_line(runs, C, study):
    parts = []
    for case in dict.fromkeys(r.spec.case.name for r in runs):
        sel = [r for r in runs if r.spec.case.name == case]
        wall = sum(r.wall for r in sel)
        parts.append(f"{case}: {len(sel)} run(s) of {sel[0].simulated:.2f} s in {wall:.1f} s "
                     f"({study.realtime_factor(sel):.2f}x real time)")
    native = sum(r.extra.get("native compilation", 0.0) for r in runs)
    once = (f" (plus {native:.1f} s to make the native code ready: compiled at the model's "
            "first run, loaded from the cache after)") if native > 0.05 else ""
    return "speed: " + "; ".join(parts) + once


def _figures(runs, out, sweep=(), gain_rows=()):
    from compiler.mt import figures as F

    paths = []
    if sweep:
        paths.append(F.fig_jset_sweep(sweep, out))
    if gain_rows:
        paths.append(F.fig_dste_gain(gain_rows, out))
    nominal = {r.spec.strategy: r for r in runs if r.spec.case.name == "nominal"}
    if 1 in nominal:
        paths.append(F.fig17_power_sources(nominal[1], out))
    if 2 in nominal:
        paths += F.fig18_19_tcrl_bounds(nominal[2], out)
    if nominal:
        paths += F.fig20_21_commands(runs, out)
    if 3 in nominal:
        paths.append(F.fig22_adfc(nominal[3], out))
    if nominal:
        paths.append(F.fig23_jerk(runs, out))
        paths.append(F.fig24_arms(runs, out))
        window = next((r.extra["spectrum_window"] for r in nominal.values()
                       if "spectrum_window" in r.extra), None)
        if window is not None:
            paths.append(F.fig25_spectrum(runs, out, window))
    if any(r.spec.case.name.startswith("case") for r in runs):
        paths.append(F.fig26_robustness(runs, out))
    if any(r.spec.case.name.startswith("dste") for r in runs):
        paths.append(F.fig16_dste(runs, out))
    if len(nominal) == 3:
        paths.append(F.summary(runs, out))
    return paths
