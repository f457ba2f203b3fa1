"""The DCCS calibration rule: ADFC and TCRL settings chosen on a training scenario, never on a study case.

A calibration engineer tunes on a test drive that is not the one reported. Here the training
scenario is a mode transition at 40 km/h with two persons on board, a 2 % grade and its own
sensor-noise seed (TRAINING; none of the study's cases: nominal 30 km/h flat, Table 3 cases
1-3, cruise 20 and 50 km/h, the Fig 16 cases). On it, the grid GRID of (K_R, K_C, tau_lead,
tau_pred) is searched for the least |jerk| max of TCRL-ADFC from the MT request on, with the
realistic sensors. The winner is written as the record PSHEV.DCCS.Calibration, which the DCCS
reads; tests/test_mt_calibration.py checks that the committed record is what the rule picks on
the grid's points it re-runs.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

TRAINING = ({"v_kmh": 40.0, "persons": 2.0, "slope": 0.02, "noise_seed": 101.0},
            {"v_kmh": 25.0, "persons": 4.0, "slope": 0.05, "noise_seed": 202.0})

# The grid. An earlier, wider search on the first drive alone (K_R 0/0.25/0.5, K_C
# 0/0.3/0.6/0.9, tau_lead 0/2.8 ms; docs/mt.md) never picked K_R = 0.5, K_C below 0.6 or a lead.
GRID = {
    "rippleModel": (0.0, 1.0),
    "K_R": (0.0, 0.25),
    "K_C": (0.6, 0.9, 1.2),
    "tau_lead": (0.0,),
    "tau_pred": (0.0, 2.4e-3),
}

PARAMETER_OF = {"rippleModel": "dccs.rippleModel", "K_R": "dccs.K_R", "K_C": "dccs.K_C", "tau_lead": "dccs.tau_lead",
                "tau_pred": "dccs.tau_pred"}


@dataclass(frozen=True)
class Trial:
    setting: tuple  # ((name, value), ...)
    jerk_max: float


def settings(grid=GRID):
    names = list(grid)
    for values in itertools.product(*(grid[n] for n in names)):
        yield tuple(zip(names, values))


def evaluate(compiled, setting, stop=None, t_from=3.5) -> Trial:
    """The worst |jerk| max of TCRL-ADFC over the training drives."""
    import numpy as np

    from compiler.runtime import simulate

    worst = 0.0
    for drive in TRAINING:
        params = {"strategy": 3.0, **{k: float(v) for k, v in drive.items()},
                  **{PARAMETER_OF[n]: float(v) for n, v in setting}}
        res = simulate(compiled, interval=1e-3, tolerance=1e-6, stop=stop, params=params,
                       progress=False)
        m = res.time >= t_from
        worst = max(worst, float(np.max(np.abs(res["plant.jerk"][m]))))
    return Trial(setting, worst)


def calibrate(compiled, grid=GRID, progress=None) -> list[Trial]:
    """Every grid point on the training scenario, best first."""
    trials = []
    for s in settings(grid):
        trials.append(evaluate(compiled, s))
        if progress is not None:
            progress(trials[-1])
    return sorted(trials, key=lambda t: t.jerk_max)


def record_text(best: Trial) -> str:
    lines = [
        "within PSHEV.DCCS;",
        "// Written by `python -m compiler.mt.calibrate` (the rule in its docstring): the ADFC and",
        "// TCRL settings with the least worst-drive |jerk| max of TCRL-ADFC on the training",
        f"// drives {TRAINING} (not study cases); |jerk| max there {best.jerk_max:.3f} m/s^3.",
        'record Calibration "ADFC and TCRL settings from the training scenario"',
    ]
    for name, value in best.setting:
        lines.append(f"  parameter Real {name} = {float(value)!r};")
    lines.append("end Calibration;")
    return "\n".join(lines) + "\n"


def main() -> None:
    import sys

    from pshev_dsl.commands.mt import _compiled

    from .cases import MODEL

    compiled = _compiled(MODEL)
    trials = calibrate(compiled, progress=lambda t: print(t.setting, round(t.jerk_max, 3),
                                                          file=sys.stderr, flush=True))
    with open(sys.argv[1] if len(sys.argv) > 1 else "/dev/stdout", "w") as f:
        f.write(record_text(trials[0]))


if __name__ == "__main__":
    main()
