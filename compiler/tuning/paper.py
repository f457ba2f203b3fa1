"""The seed paper's printed observer results (section V.B) and the side-by-side comparison."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .observer import Evaluation, ObserverParameters, ObserverProblem, build_problem, evaluate

PAPER_KAPPA_1 = 25.45
PAPER_L = (-1.4041, 0.0227)
PAPER_E_LIM = 0.017
PAPER_TORQUE_ERROR = 33.57  # N.m, "0.0166 * T_TI_nom * i0"
PAPER_SHARE_LIMIT = 0.03  # "less than 3 % of the maximum drive shaft torque"


def implied_ring_inertia(params: ObserverParameters) -> float:
    """I_R for which the printed (kappa_1, L) give the printed e_lim = 0.017 through (59),
    keeping T_TI_nom, I_L and H: L*G must equal |a1 + a2| / e_lim."""
    p = params.as_dict()
    l1, l2 = PAPER_L
    s = abs(l1 * p["H11"] + l2 * p["H21"] + l1 * p["H12"] + l2 * p["H22"])
    g1 = (s / (PAPER_E_LIM * p["omega_inf"]) - l2 * p["G2"]) / l1
    return -p["T_TI_nom"] / g1


def implied_kappa2() -> float:
    """kappa_2 for which the printed kappa_1, L, H make bound (57) equal e_lim (fitness 0)."""
    l1, l2 = PAPER_L
    n2 = (l1 * 14.8) ** 2 + (l2 * 28.55) ** 2
    return n2 / (4 * PAPER_KAPPA_1 * PAPER_E_LIM)


def params_with_ring_inertia(params: ObserverParameters, I_R: float) -> ObserverParameters:
    """The same parameters with I_R (and G1 = -T_TI_nom / I_R) replaced."""
    v = params.as_dict()
    v["I_R"], v["G1"] = I_R, -v["T_TI_nom"] / I_R
    src = dict(params.sources)
    src["I_R"] = src["G1"] = "implied"
    return replace(params, values=tuple((n, v[n]) for n, _ in params.values),
                   sources=tuple((n, src[n]) for n, _ in params.sources))


@dataclass(frozen=True)
class Column:
    title: str
    problem: ObserverProblem
    I_R: float
    evaluation: Evaluation


def paper_point_column(title: str, params: ObserverParameters) -> Column:
    problem = build_problem(params)
    return Column(title, problem, params["I_R"], evaluate(problem, PAPER_KAPPA_1, PAPER_L))


def comparison_rows(columns: list[Column]) -> list[tuple[str, str, list[str]]]:
    """(quantity, paper's printed value, one cell per column)."""
    def cells(fn):
        return [fn(c) for c in columns]

    def torque(c, x):
        return x * c.problem.T_TI_nom * c.problem.i0

    return [
        ("I_R (kg.m2)", "not printed", cells(lambda c: _g(c.I_R))),
        ("G = (G1, G2) (rad/s2)", "not printed (Table 2 missing)",
         cells(lambda c: f"({_g(c.problem.G[0])}, {_g(c.problem.G[1])})")),
        ("kappa_2 (1/s)", f"not printed ({_g(implied_kappa2())} implied by (57) = (59))",
         cells(lambda c: _g(c.problem.kappa_2))),
        ("kappa_1 (1/s)", _g(PAPER_KAPPA_1), cells(lambda c: _g(c.evaluation.kappa_1))),
        ("L = (l1, l2)", f"({PAPER_L[0]}, {PAPER_L[1]})",
         cells(lambda c: f"({_g(c.evaluation.L[0])}, {_g(c.evaluation.L[1])})")),
        ("L*G (1/s)", "not printed (about 1184 implied by (59))",
         cells(lambda c: _g(c.evaluation.LG))),
        ("e_lim(inf), eq (59)", _g(PAPER_E_LIM), cells(lambda c: _g(c.evaluation.e_lim))),
        ("bound on e(inf)^2, eq (57)", "not printed", cells(lambda c: _g(c.evaluation.bound))),
        ("fitness F_GA, eq (60)", "not printed", cells(lambda c: _g(c.evaluation.fitness))),
        ("margin of (51) = 1st LMI of (58) (1/s)", "not printed",
         cells(lambda c: _g(c.evaluation.margin_51))),
        ("min eigenvalue, 2nd LMI of (58)", "not printed",
         cells(lambda c: _g(c.evaluation.lmi2_min_eig))),
        ("drive-shaft torque error e_lim*T_TI_nom*i0 (N.m)", f"{PAPER_TORQUE_ERROR}",
         cells(lambda c: _g(torque(c, c.evaluation.e_lim)))),
        ("same, share of T_TI_nom*i0", "< 3 % (1.66 %)",
         cells(lambda c: f"{100 * c.evaluation.e_lim:.3g} %")),
        ("ISS bound sqrt((57))*T_TI_nom*i0 (N.m)", "not printed",
         cells(lambda c: _g(torque(c, math.sqrt(c.evaluation.bound))))),
    ]


def format_table(columns: list[Column]) -> str:
    """A Markdown table: quantity | paper | one column per case."""
    head = ["quantity", "paper (printed)"] + [c.title for c in columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, paper, cells in comparison_rows(columns):
        lines.append("| " + " | ".join([name, paper] + cells) + " |")
    return "\n".join(lines)


def _g(x: float) -> str:
    return f"{x:.5g}"
