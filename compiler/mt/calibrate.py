"""The DCCS calibration rule: ADFC and TCRL settings chosen on training drives, never on a study case.

A calibration engineer tunes on test drives that are not the ones reported. Here the training
drives are two mode transitions of their own (TRAINING: 40 km/h with two persons on a 2 %
grade, 25 km/h with four persons on 5 %, each with its own sensor-noise seed; none of the
study's cases: nominal 30 km/h flat, Table 3 cases 1-3, cruise 20 and 50 km/h, the Fig 16
cases). On them, a grid of settings (PLANS: per plant) is searched for the least worst-drive
metric of TCRL-ADFC from the MT request on, with the realistic sensors (ties broken by the
metric's mean over the drives): |jerk| max on the ideal lever, the felt jerk (<= 100 Hz) on the compliant planetary, whose raw jerk is its
meshes' kHz vibration. The winner is written as the record PSHEV.DCCS.Calibration (ideal
lever) or as the modifiers of PSHEV.Scenarios.ModeTransitionCompliant (compliant);
tests/test_mt_calibration.py checks that the committed record is what the rule picks on the
grid's points it re-runs.

    pshev calibrate [--plant ideal|compliant] [--out FILE.pshev]
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

from .cases import MODELS

TRAINING = ({"v_kmh": 40.0, "persons": 2.0, "slope": 0.02, "noise_seed": 101.0},
            {"v_kmh": 25.0, "persons": 4.0, "slope": 0.05, "noise_seed": 202.0})

# The ideal lever's grid. An earlier, wider search on the first drive alone (K_R 0/0.25/0.5,
# K_C 0/0.3/0.6/0.9, tau_lead 0/2.8 ms; docs/mt.md) never picked K_R = 0.5, K_C below 0.6 or
# a lead. K_R = 0.5 and K_C = 1.5 (session 6) put the pick, K_R = 0 and K_C = 0.9, inside the
# grid. (With the driveline Kalman filter as the ring channel's estimate, dsteSource = 2, the
# rule picks K_R = 0.25 and K_C = 1.2, 31.34 m/s^3: docs/mt.md section 0.)
GRID = {
    "rippleModel": (0.0, 1.0),
    "K_R": (0.0, 0.25, 0.5),
    "K_C": (0.6, 0.75, 0.9, 1.2, 1.5),
    "tau_lead": (0.0,),
    "tau_pred": (0.0, 2.4e-3),
    "carrierSource": (1.0,),
}
# The compliant planetary's: the carrier torque from the damper twist (1) or from the motors'
# reactions (2): the twist's carrier angle comes from the rigid-lever kinematics, which the
# meshes' deflection breaks.
GRID_COMPLIANT = {
    "rippleModel": (1.0,),
    "K_R": (0.0,),
    "K_C": (0.0, 0.3, 0.6),
    "tau_lead": (0.0,),
    "tau_pred": (0.0, 2.4e-3),
    "carrierSource": (1.0, 2.0),
}


@dataclass(frozen=True)
class Plan:
    model: str
    grid: dict
    metric: str  # "jerk": |jerk| max; "felt": of the acceleration band-limited to 100 Hz
    method: str | None  # None: the runtime's default


PLANS = {"ideal": Plan(MODELS["ideal"], GRID, "jerk", None),
         "compliant": Plan(MODELS["compliant"], GRID_COMPLIANT, "felt", None)}


@dataclass(frozen=True)
class Trial:
    setting: tuple  # ((name, value), ...): fields of the record PSHEV.DCCS.Calibration
    jerk_max: float  # the plan's metric on the worse training drive
    mean: float = 0.0  # its mean over the training drives: breaks ties of jerk_max


def settings(grid=GRID):
    names = list(grid)
    for values in itertools.product(*(grid[n] for n in names)):
        yield tuple(zip(names, values))


def evaluate(compiled, setting, plan: Plan = PLANS["ideal"], stop=None, t_from=3.5) -> Trial:
    """The worst metric of TCRL-ADFC over the training drives."""
    import numpy as np

    from compiler.runtime import simulate

    from .metrics import felt_jerk_max

    values = []
    for drive in TRAINING:
        params = {"strategy": 3.0, **{k: float(v) for k, v in drive.items()},
                  **{f"dccs.cal.{n}": float(v) for n, v in setting}}
        res = simulate(compiled, interval=1e-3, tolerance=1e-6, stop=stop, params=params,
                       progress=False, method=plan.method)
        m = res.time >= t_from
        value = (felt_jerk_max(res.time, res["plant.acc"], t_from) if plan.metric == "felt"
                 else float(np.max(np.abs(res["plant.jerk"][m]))))
        values.append(value)
    return Trial(setting, max(values), sum(values) / len(values))


def calibrate(compiled, plan: Plan = PLANS["ideal"], progress=None) -> list[Trial]:
    """Every grid point on the training drives, best first."""
    trials = []
    for s in settings(plan.grid):
        trials.append(evaluate(compiled, s, plan))
        if progress is not None:
            progress(trials[-1])
    return sorted(trials, key=lambda t: (t.jerk_max, t.mean))


def _header(best: Trial, metric: str) -> list[str]:
    what = "felt jerk (<= 100 Hz)" if metric == "felt" else "|jerk| max"
    return [
        "// Written by `pshev calibrate` (the rule of compiler/mt/calibrate.py): the ADFC and",
        f"// TCRL settings with the least worst-drive {what} of TCRL-ADFC on the training",
        f"// drives {TRAINING} (not study cases); {what} there {best.jerk_max:.3f} m/s^3.",
    ]


def record_text(best: Trial, metric: str = "jerk") -> str:
    lines = ["within PSHEV.DCCS;", *_header(best, metric),
             'record Calibration "ADFC and TCRL settings from the training drives"']
    for name, value in best.setting:
        lines.append(f"  parameter Real {name} = {float(value)!r};")
    lines.append("end Calibration;")
    return "\n".join(lines) + "\n"


def compliant_scenario_text(best: Trial) -> str:
    mods = ", ".join(f"{n}={float(v)!r}" for n, v in best.setting)
    return "\n".join([
        "within PSHEV.Scenarios;", *_header(best, "felt"),
        'model ModeTransitionCompliant "The mode transition of ModeTransition on the compliant '
        'planetary of seed eq (3)-(8) (the paper\'s plant), with its own calibration"',
        f"  extends ModeTransition(compliantGears=true, dccs(cal({mods})));",
        "  annotation(experiment(StartTime=3.0, StopTime=5.5, Interval=0.001, "
        "Tolerance=1e-6));",
        "end ModeTransitionCompliant;"]) + "\n"
