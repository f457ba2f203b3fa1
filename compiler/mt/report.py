"""The Table 4 analogue of a study: |jerk| max, A_RMS max and improvements, beside the paper."""
from __future__ import annotations

from dataclasses import dataclass

from . import cases as C
from .metrics import improvement


@dataclass(frozen=True)
class Row:
    case: str
    strategy: str
    jerk_max: float
    t_jerk_max: float
    arms_max: float
    jerk_felt: float  # m/s^3, of the acceleration band-limited to 100 Hz
    vs_bc: float | None  # % improvement of |jerk| max against BC of the same case
    vs_tcrl: float | None  # % improvement of |jerk| max against TCRL of the same case
    wall: float
    simulated: float


def table(runs) -> list[Row]:
    by = {(r.spec.case.name, C.STRATEGIES[r.spec.strategy]): r for r in runs}
    rows = []
    for r in runs:
        case, name = r.spec.case.name, C.STRATEGIES[r.spec.strategy]
        bc, tc = by.get((case, "BC")), by.get((case, "TCRL"))
        vs_bc = improvement(bc.metrics.jerk_max, r.metrics.jerk_max) if bc and name != "BC" else None
        vs_tc = (improvement(tc.metrics.jerk_max, r.metrics.jerk_max)
                 if tc and name == "TCRL-ADFC" else None)
        rows.append(Row(case, name, r.metrics.jerk_max, r.metrics.t_jerk_max, r.metrics.arms_max,
                        r.metrics.jerk_felt, vs_bc, vs_tc, r.wall, r.simulated))
    return rows


def _pct(x):
    return "" if x is None else f"{x:.2f} %"


def text(runs, j_set: float, arms_window: float) -> str:
    rows = table(runs)
    lines = [f"Table 4 analogue (preset jerk j_set = {j_set:g} m/s^3; metrics from the MT "
             f"request t = {C.T_MT:g} s to the end of the run)",
             f"  |jerk| max: largest |d2v/dt2| of the vehicle; A_RMS max: largest ISO 2631-1 "
             f"running RMS (W_d weighting, tau = {arms_window:g} s) of the vehicle acceleration; "
             f"<=100 Hz: |jerk| max of the acceleration band-limited to 100 Hz",
             ""]
    head = (f"  {'case':<9}{'strategy':<11}{'|jerk| max':>12}{'at t':>8}{'<=100 Hz':>10}"
            f"{'A_RMS max':>12}"
            f"{'vs BC':>10}{'vs TCRL':>10}{'paper |jerk|':>14}{'paper vs BC':>13}"
            f"{'paper vs TCRL':>15}")
    lines += [head, "  " + "-" * (len(head) - 2)]
    for row in rows:
        paper = row.case == "nominal" and abs(j_set - C.PAPER.j_set) < 1e-12
        pj = f"{C.PAPER.jerk_max[row.strategy]:.2f}" if paper else ""
        pb = _pct(C.PAPER.improvement_vs_bc.get(row.strategy)) if paper else ""
        pt = _pct(C.PAPER.improvement_vs_tcrl) if paper and row.strategy == "TCRL-ADFC" else ""
        lines.append(f"  {row.case:<9}{row.strategy:<11}{row.jerk_max:>10.2f}  "
                     f"{row.t_jerk_max:>7.3f}{row.jerk_felt:>10.2f}{row.arms_max:>12.4f}"
                     f"{_pct(row.vs_bc):>10}"
                     f"{_pct(row.vs_tcrl):>10}{pj:>14}{pb:>13}{pt:>15}")
    lines.append("  units: |jerk| m/s^3, t s, A_RMS m/s^2; the paper prints no A_RMS values")
    return "\n".join(lines)


def as_json(runs, j_set: float, arms_window: float) -> dict:
    return {"j_set": j_set, "t_from": C.T_MT, "arms_window": arms_window,
            "runs": [row.__dict__ for row in table(runs)],
            "paper": {"jerk_max": C.PAPER.jerk_max,
                      "improvement_vs_bc": C.PAPER.improvement_vs_bc,
                      "improvement_vs_tcrl": C.PAPER.improvement_vs_tcrl}}
