"""`pshev tune-observer` (issue 6): the DSTE gain problem, the GA, the ISS claims, the outputs.

Numbers are checked against independent computations: the LMIs of (58) by scipy eigenvalues
and Schur complements written here, the fitness against scipy's differential_evolution on the
same box and constraints, the error dynamics against the closed form of (48).
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.linalg import eigvalsh
from scipy.optimize import NonlinearConstraint, differential_evolution

from compiler.tuning.ga import GAOptions, _migrate, penalised, Encoding, tune
from compiler.tuning.iss import simulate_error, worst_constant_disturbance
from compiler.tuning.observer import (Box, build_problem, evaluate, feasible_box,
                                      kappa2_from_convergence_time, resolve_parameters)
from compiler.tuning.paper import (PAPER_E_LIM, PAPER_KAPPA_1, PAPER_L, implied_ring_inertia,
                                   params_with_ring_inertia)
from pshev_dsl.commands import tune_observer
from pshev_dsl.diagnostics import UsageError

T_NOM = 33.57 / (0.0166 * 4.044)  # the paper's "0.0166 * T_TI_nom * i0 = 33.57 N.m"
I_L = 1538 * 0.31 ** 2 / 4.044 ** 2  # m r^2 / i0^2, Table 1
SMALL = GAOptions(population_size=20, generations=60, stall_generations=30, seed=1)


@pytest.fixture(scope="module")
def table1():
    return build_problem(resolve_parameters({}))


@pytest.fixture(scope="module")
def implied():
    """Table 1 with I_R such that the paper's printed kappa_1, L give e_lim = 0.017."""
    params = resolve_parameters({})
    return build_problem(params_with_ring_inertia(params, implied_ring_inertia(params)))


@pytest.fixture(scope="module")
def tuned(table1):
    return tune(table1, feasible_box(table1), SMALL)


def _args(*argv):
    parser = argparse.ArgumentParser()
    tune_observer.add_arguments(parser)
    return parser.parse_args(list(argv))


# ---------------------------------------------------------------- the problem
def test_matrices_from_table1(table1):
    assert table1.T_TI_nom == pytest.approx(T_NOM, rel=1e-12)
    assert T_NOM == pytest.approx(500.07, abs=0.01)
    assert table1.G == pytest.approx((-T_NOM / 0.0017, T_NOM / I_L), rel=1e-12)
    assert table1.A == pytest.approx((2864 / T_NOM, -2864 / T_NOM), rel=1e-12)
    assert table1.B == pytest.approx((15 / T_NOM, -15 / T_NOM), rel=1e-12)
    assert table1.H == ((14.8, 0.0), (0.0, 28.55))
    # NOTES.md: with the printed L, L*G is about 4e5 1/s
    assert evaluate(table1, PAPER_KAPPA_1, PAPER_L).LG == pytest.approx(4.13e5, rel=1e-3)


def test_box_bounds_the_feasible_ellipse(table1):
    """Random feasible points all lie in the box; the box edges are touched by the ellipse."""
    box = feasible_box(table1)
    rng = np.random.default_rng(0)
    (klo, khi), (alo, ahi), (blo, bhi) = box.rows
    L = rng.uniform([alo - 50, blo - 50], [ahi + 50, bhi + 50], size=(20000, 2))
    k1 = 1e-3
    g = L @ np.array(table1.G)
    a = L @ np.array(table1.H)
    ok = g - k1 - table1.kappa_2 - np.einsum("ij,ij->i", a, a) >= 0
    assert ok.sum() > 1000
    assert np.all((L[ok, 0] >= alo) & (L[ok, 0] <= ahi) & (L[ok, 1] >= blo) & (L[ok, 1] <= bhi))
    center = 0.5 * np.array([alo + ahi, blo + bhi])
    assert evaluate(table1, k1, center).schur_margin > 0
    assert evaluate(table1, k1, [ahi + 1e-6 * (ahi - alo), center[1]]).schur_margin < 0


# ---------------------------------------------------------------- the search
def _independent_check(problem, kappa_1, L):
    """(51) and both LMIs of (58) from scratch with scipy, plus the Schur complement."""
    G, H = np.array(problem.G), np.array(problem.H)
    L = np.asarray(L)
    s = float(L @ G) - kappa_1 - problem.kappa_2
    a = L @ H
    m2 = np.block([[np.array([[s]]), a[None, :]], [a[:, None], np.eye(2)]])
    return s, float(eigvalsh([[s]])[0]), float(eigvalsh(m2).min()), s - float(a @ a)


def test_gain_satisfies_51_and_both_lmis(table1, tuned):
    ev = tuned.evaluation
    s51, lmi1, lmi2, schur = _independent_check(table1, ev.kappa_1, ev.L)
    assert ev.kappa_1 > 0
    assert s51 >= 0 and lmi1 >= 0 and lmi2 >= 0 and schur >= 0
    assert ev.lmi2_min_eig == pytest.approx(lmi2, rel=1e-9, abs=1e-9)
    assert ev.margin_51 == pytest.approx(s51, rel=1e-12)
    # eq (59) and (57) recomputed: e_lim = |a1 + a2| / LG, bound = |LH|^2 / (4 k1 k2)
    a = np.asarray(ev.L) @ np.array(table1.H)
    LG = float(np.asarray(ev.L) @ np.array(table1.G))
    assert ev.e_lim == pytest.approx(abs(a.sum()) / LG, rel=1e-12)
    assert ev.bound == pytest.approx(a @ a / (4 * ev.kappa_1 * table1.kappa_2), rel=1e-12)


def _de_fitness(problem, box: Box, seed: int) -> float:
    """differential_evolution on the same box (kappa_1 on a log scale) and constraints."""
    G, H, k2 = np.array(problem.G), np.array(problem.H), problem.kappa_2
    (klo, khi), (alo, ahi), (blo, bhi) = box.rows

    def point(u):
        return klo * (khi / klo) ** u[0], np.array([alo + u[1] * (ahi - alo),
                                                    blo + u[2] * (bhi - blo)])

    def fitness(u):
        k1, L = point(u)
        a = L @ H
        return abs(a @ a / (4 * k1 * k2) - abs(a.sum()) / (L @ G))

    def constraints(u):
        k1, L = point(u)
        return list(_independent_check(problem, k1, L)[1:3])

    res = differential_evolution(fitness, [(0, 1)] * 3, seed=seed, tol=1e-10, maxiter=300,
                                 constraints=NonlinearConstraint(constraints, 0, np.inf))
    assert min(constraints(res.x)) >= 0
    return float(res.fun)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_fitness_matches_differential_evolution(table1, tuned):
    """Default box: (60) vanishes on a surface; both optimizers must reach it."""
    f_de = _de_fitness(table1, feasible_box(table1), seed=3)
    assert abs(tuned.evaluation.fitness - f_de) <= 1e-6
    assert tuned.evaluation.fitness <= 1e-9


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_fitness_matches_de_where_the_minimum_is_not_zero(table1):
    """A box around the paper's gain, where bound (57) exceeds e_lim everywhere."""
    box = Box(kappa_1=(20.0, 30.0), l1=(-1.6, -1.2), l2=(0.0, 0.05))
    ours = tune(table1, box, SMALL).evaluation.fitness
    f_de = _de_fitness(table1, box, seed=5)
    assert f_de > 1e-3
    assert abs(ours - f_de) <= 1e-6


def test_same_seed_same_result(table1):
    box = feasible_box(table1)
    opts = GAOptions(population_size=12, generations=25, seed=7, polish=False, islands=2,
                     migration_interval=5)
    a, b = tune(table1, box, opts), tune(table1, box, opts)
    assert a.x == b.x and a.history == b.history
    c = tune(table1, box, GAOptions(population_size=12, generations=25, seed=8, polish=False,
                                    islands=2, migration_interval=5))
    assert c.history != a.history


def test_history_best_is_monotone_with_elitism(tuned):
    best = [h.best for h in tuned.history]
    assert all(b1 <= b0 for b0, b1 in zip(best, best[1:]))
    assert tuned.ga_fitness == pytest.approx(best[-1], rel=1e-12)
    assert tuned.evaluation.fitness <= tuned.ga_fitness


def test_every_generation_makes_new_children_even_without_elites(table1):
    opts = GAOptions(population_size=6, generations=8, elite_count=0, polish=False, seed=4)
    res = tune(table1, feasible_box(table1), opts)
    assert res.evaluations >= opts.generations * opts.population_size
    assert len({h.mean for h in res.history}) > 1


def test_migration_copies_best_forward(table1):
    enc = Encoding(feasible_box(table1))

    class Island:
        def __init__(self, pop):
            self.population = pop

    rng = np.random.default_rng(2)
    islands = [Island(rng.random((10, 3))) for _ in range(3)]
    before = [i.population.copy() for i in islands]
    _migrate(table1, enc, islands, 0.2)
    for k, isl in enumerate(islands):
        src = before[(k - 1) % 3]
        best_src = src[np.argsort(penalised(table1, enc, src))[:2]]
        for row in best_src:
            assert any(np.array_equal(row, r) for r in isl.population)


# ---------------------------------------------------------------- the ISS claims
def test_error_decays_at_least_at_kappa2(implied):
    """omega = 0: |e(t)| <= |e0| exp(-kappa_2 t); it decays exactly at L*G >= kappa_1 + kappa_2."""
    res = tune(implied, feasible_box(implied), SMALL)
    ev = res.evaluation
    tr = simulate_error(implied, ev.kappa_1, ev.L, lambda t: np.zeros(2), 8 / implied.kappa_2,
                        400, e0=0.5, f=lambda t: np.array([300.0, -4.0]))
    assert np.all(np.abs(tr.e) <= 0.5 * np.exp(-implied.kappa_2 * tr.t) + 1e-12)
    assert tr.e == pytest.approx(0.5 * np.exp(-ev.LG * tr.t), abs=1e-10)
    assert ev.LG >= ev.kappa_1 + implied.kappa_2


@pytest.mark.parametrize("kind", ["worst constant", "sines", "switching"])
def test_error_stays_below_bound_57(implied, kind):
    """Plant (38)-(40) + observer (46) with ||omega(t)||_2 <= 1: e^2 obeys (56) and (57)."""
    k1, L = PAPER_KAPPA_1, np.array(PAPER_L)
    w_star = worst_constant_disturbance(implied, L)
    omega = {"worst constant": lambda t: w_star,
             "sines": lambda t: np.array([np.sin(300 * t), np.cos(470 * t)]) / math.sqrt(2),
             "switching": lambda t: w_star * (1 if int(t * 400) % 2 == 0 else -1)}[kind]
    tr = simulate_error(implied, k1, L, omega, 10 / implied.kappa_2, 2000, e0=1.0,
                        f=lambda t: np.array([50.0 * np.sin(20 * t), -2.0]))
    b57 = evaluate(implied, k1, L).bound
    assert np.all(tr.e ** 2 <= tr.bound_sq + 1e-12)
    assert np.max(tr.e[-200:] ** 2) <= b57
    # the plant+observer error is exactly the error dynamics (48) with B*dy/dt (NOTES.md)
    assert np.max(np.abs(tr.e - tr.e_48)) <= 1e-9


def test_worst_constant_disturbance_reaches_its_steady_state(implied):
    L = np.array(PAPER_L)
    w = worst_constant_disturbance(implied, L)
    tr = simulate_error(implied, PAPER_KAPPA_1, L, lambda t: w, 0.05, 500)
    ev = evaluate(implied, PAPER_KAPPA_1, L)
    steady = -float(np.asarray(ev.LH) @ w) / ev.LG
    assert tr.e[-1] == pytest.approx(steady, rel=1e-9)
    assert steady ** 2 <= ev.bound


# ---------------------------------------------------------------- the paper
def test_paper_numbers_are_consistent_with_kappa2_250_but_not_with_table1_G(table1, implied):
    paper_t1 = evaluate(table1, PAPER_KAPPA_1, PAPER_L)
    paper_imp = evaluate(implied, PAPER_KAPPA_1, PAPER_L)
    # bound (57) does not depend on G: with kappa_2 = 250 it is the printed 0.017
    assert paper_t1.bound == pytest.approx(0.016985, rel=1e-4)
    assert paper_imp.e_lim == pytest.approx(PAPER_E_LIM, rel=1e-9)
    assert paper_imp.LG == pytest.approx(1184.3, rel=1e-4)
    assert implied.G[0] == pytest.approx(-842.54, rel=1e-4)
    assert paper_t1.e_lim == pytest.approx(4.874e-5, rel=1e-3)  # 350 times smaller
    assert paper_t1.feasible and paper_imp.feasible


def test_compare_paper_table_in_output(capsys):
    argv = ("--compare-paper", "--quiet", "--generations", "30", "--stall-generations", "10")
    assert tune_observer.run(_args(*argv)) == 0
    out = capsys.readouterr().out
    table = out[out.index("| quantity"):]
    rows = {line.split("|")[1].strip(): line for line in table.splitlines()[2:]}
    assert "25.45" in rows["kappa_1 (1/s)"]
    assert "(-1.4041, 0.0227)" in rows["L = (l1, l2)"]
    assert "| 0.017 |" in rows["e_lim(inf), eq (59)"]
    assert "33.57" in rows["drive-shaft torque error e_lim*T_TI_nom*i0 (N.m)"]
    assert len(rows) == 14


# ---------------------------------------------------------------- outputs
def test_json_plot_and_record(tmp_path, capsys):
    png, rec = tmp_path / "fig15.png", tmp_path / "gain.pshev"
    argv = ("--json", "--quiet", "--generations", "20", "--stall-generations", "10",
            "--plot", str(png), "--write", str(rec), "--param", "I_R=0.5935")
    assert tune_observer.run(_args(*argv)) == 0
    data = json.loads(capsys.readouterr().out)
    res = data["result"]
    assert res["feasible"] and res["lmi2_min_eig"] >= 0 and res["margin_51"] >= 0
    assert len(data["history"]["best"]) == data["ga"]["generations"] + 1
    assert data["parameters"]["I_R"] == {"value": 0.5935, "source": "given"}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = rec.read_text()
    assert text.startswith("within PSHEV;") and "record ObserverGain" in text
    assert f"parameter Real l1(unit=\"s/rad\") = {res['L'][0]!r}" in text
    assert text.rstrip().endswith("end ObserverGain;")


def _parser_or_skip():
    try:
        from pshev_dsl.parser import parse_file
    except Exception as exc:  # the parser is written in parallel
        pytest.skip(f"pshev_dsl.parser not available: {exc}")
    return parse_file


def test_record_round_trips_through_the_parser(tmp_path, capsys):
    parse_file = _parser_or_skip()
    from compiler.tuning.params import literal_parameters

    rec = tmp_path / "gain.pshev"
    argv = ("--quiet", "--generations", "10", "--stall-generations", "5", "--write", str(rec))
    tune_observer.run(_args(*argv))
    values = {k: v.value for k, v in literal_parameters(parse_file(str(rec))).items()}
    out = capsys.readouterr().out
    assert f"{values['kappa_1']:.10g}" in out and f"{values['l1']:.10g}" in out
    assert values["kappa_2"] == 250.0 and values["T_TI_nom"] == pytest.approx(T_NOM)


def test_parameters_from_a_pshev_record(tmp_path, capsys):
    _parser_or_skip()
    f = tmp_path / "plant.pshev"
    f.write_text('record Plant "Table 1 and an observer design"\n'
                 '  parameter Real i0 = 4.044;\n'
                 '  parameter Real T_TI_nom(unit="N.m") = 2*250;\n'
                 '  parameter Real I_R = 0.5 + 0.0935 "equivalent ring inertia";\n'
                 '  parameter Real J_engine = 0.18 "not an observer parameter";\n'
                 '  parameter Real H22 = (14.8 + 42.3)/2;\n'
                 'end Plant;\n')
    argv = ("--params", str(f), "--json", "--quiet", "--generations", "5", "--param", "H11=15")
    tune_observer.run(_args(*argv))
    p = json.loads(capsys.readouterr().out)["parameters"]
    assert p["T_TI_nom"]["value"] == 500.0 and p["I_R"]["value"] == pytest.approx(0.5935)
    assert p["H22"]["value"] == pytest.approx(28.55) and p["H11"]["value"] == 15.0
    assert p["G1"] == {"value": pytest.approx(-500.0 / 0.5935), "source": "derived"}


def test_convergence_time_sets_kappa2(capsys):
    assert kappa2_from_convergence_time(0.02, 0.02) == pytest.approx(math.log(50) / 0.02)
    tune_observer.run(_args("--convergence-time", "0.02", "--json", "--quiet",
                            "--generations", "5"))
    assert json.loads(capsys.readouterr().out)["problem"]["kappa_2"] == pytest.approx(
        math.log(50) / 0.02)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("argv, message", [
    (("--param", "G1=0", "--param", "G2=0"), "G is singular"),
    (("--param", "T_TI_nom=0"), "T_TI_nom must be a nonzero"),
    (("--kappa2", "1e9"), "kappa_2 = 1e+09 1/s is infeasible"),
    (("--kappa2", "-5"), "kappa_2 must be positive"),
    (("--population-size", "-20"), "population size must be an integer >= 2"),
    (("--generations", "-1"), "generations must be an integer >= 0"),
    (("--param", "I_R=-0.0017"), "I_R must be positive"),
    (("--param", "H11=0", "--param", "H22=0"), "H = [[0.0, 0.0], [0.0, 0.0]] is singular"),
    (("--param", "I_Q=1"), "unknown observer parameter(s): I_Q"),
    (("--param", "I_R"), "--param expects NAME=VALUE"),
    (("--kappa1-range", "0", "10"), "kappa_1 must be positive"),
    (("--convergence-time", "0"), "convergence time must be positive"),
])
def test_bad_input_is_a_usage_error(argv, message):
    with pytest.raises(UsageError) as err:
        tune_observer.run(_args("--quiet", "--generations", "3", *argv))
    assert message in err.value.message


_RUN = ("import argparse, sys\n"
        "from pshev_dsl.commands import tune_observer as t\n"
        "from pshev_dsl.diagnostics import PshevError\n"
        "p = argparse.ArgumentParser(); t.add_arguments(p)\n"
        "try:\n"
        "    sys.exit(t.run(p.parse_args(sys.argv[1:])))\n"
        "except PshevError as e:\n"
        "    print('error: ' + e.message, file=sys.stderr); sys.exit(2)\n")


def test_infeasible_kappa2_exits_with_status_2():
    done = subprocess.run([sys.executable, "-c", _RUN, "--kappa2", "1e9", "--quiet"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "error: kappa_2 = 1e+09 1/s is infeasible" in done.stderr


def test_cli_exit_status_2_for_singular_G():
    done = subprocess.run([sys.executable, "-m", "pshev_dsl", "tune-observer", "--param",
                           "G1=0", "--param", "G2=0"], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2
    assert "G is singular" in done.stderr
