"""Strategies, cases and the paper's printed numbers for the mode-transition study."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MODEL = "PSHEV.Scenarios.ModeTransition"
MODELS = {"ideal": MODEL, "compliant": "PSHEV.Scenarios.ModeTransitionCompliant"}

# Scenario parameters `pshev mt --param NAME=VALUE` documents (any ModeTransition parameter is
# accepted; these are the ones a study varies).
SCENARIO_PARAMETERS = {
    "v_kmh": "cruise speed at the start and at the MT request (km/h, default 30)",
    "t_MT": "time of the MT request (s, default 3.5)",
    "j_set": "preset jerk of the TCRL (m/s^3, default 7)",
    "persons": "persons on board besides the driver, 75 kg each (default 0)",
    "slope": "road slope, rise over run (default 0)",
    "noise_seed": "seed of the sensor noise (default 0)",
    "noise": "sensor noise scale: 1 = the stated levels (default), 0 = ideal sensors",
}
JSET_SWEEP = (3.0, 5.0, 7.0, 10.0, 15.0)

STRATEGIES = {1: "BC", 2: "TCRL", 3: "TCRL-ADFC"}
STRATEGY_IDS = {name: k for k, name in STRATEGIES.items()}

T_MT = 3.5  # s, the MT request (seed section V.C)
SPECTRUM_WINDOW = (4.1, 4.3)  # s, Fig 25 of the paper
SPECTRUM_LENGTH = 0.2  # s, the length of the paper's window
SPECTRUM_DELAY = 0.05  # s, after the engine reaches its ECVT speed (early firing)
PERSON_MASS = 75.0  # kg, one person on board (Table 3/5 give the mass in persons)
BASE_MASS = 1538.0  # kg, Table 1


@dataclass(frozen=True)
class Case:
    """A parameter set of the scenario. `params` are ModeTransition parameters."""

    name: str
    title: str
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class PaperTable4:
    """Seed Table 4 and section V.C as printed (simulation, preset jerk 7 m/s^3)."""

    jerk_max: dict = field(default_factory=lambda: {"BC": 85.91, "TCRL": 17.5, "TCRL-ADFC": 7.02})
    improvement_vs_bc: dict = field(default_factory=lambda: {"TCRL": 79.63, "TCRL-ADFC": 91.83})
    improvement_vs_tcrl: float = 59.89
    j_set: float = 7.0
    spectrum_frequency: float = 40.0  # Hz, Fig 25


PAPER = PaperTable4()

NOMINAL = Case("nominal", "nominal: m = 1538 kg, flat road, exact estimates")


def table3_cases(seed: int = 0) -> list[Case]:
    """The robustness cases. The simulation Table 3 is not in the text; its experimental twin,
    Table 5, is: TI damping the controller assumes 13.5 / 15 / 13.5 N.m.s/rad (plant 15),
    persons on board (case 1 blank in the print: taken as 1) 1 / 3 / 5, road slope random in
    0-9 %, and 3 % / 5 % / 5 % errors of the carrier torque, wheel speed and ring torque
    estimates. The slope of each case is drawn once from U(0, 0.09) with `seed`; the errors
    are applied as estimate = (1 + e)*true (all estimates too high)."""
    rng = np.random.default_rng(seed)
    slopes = rng.uniform(0.0, 0.09, size=3)
    rows = [(1, 13.5, 1, 0.03), (2, 15.0, 3, 0.05), (3, 13.5, 5, 0.05)]
    out = []
    for (k, c_ti, persons, err), slope in zip(rows, slopes):
        params = {"C_TI_ctrl": c_ti, "persons": persons, "slope": float(slope),
                  "err_carrier": err, "err_wheel": err, "err_ring": err}
        title = (f"case {k}: C_TI(ctrl) = {c_ti:g}, {persons} person(s) "
                 f"(m = {BASE_MASS + persons * PERSON_MASS:.0f} kg), slope {100 * slope:.2f} %, "
                 f"MI {100 * err:.0f} %")
        out.append(Case(f"case{k}", title, params))
    return out


def speed_cases() -> list[Case]:
    """The nominal case at cruise speeds of 20 and 50 km/h."""
    return [Case(f"v{v}", f"cruise {v} km/h (otherwise nominal)", {"v_kmh": float(v)})
            for v in (20, 50)]


def dste_cases() -> list[Case]:
    """Fig 16: (a) m = 1530 kg, flat; (b) m = 2000 kg, slope 9 %."""
    return [Case("dste_a", "Fig 16(a): m = 1530 kg, slope 0", {"m_base": 1530.0, "slope": 0.0}),
            Case("dste_b", "Fig 16(b): m = 2000 kg, slope 9 %", {"m_base": 2000.0, "slope": 0.09})]


def run_params(case: Case, strategy: int, j_set: float) -> dict:
    """The parameter overrides of one run."""
    return {"strategy": strategy, "j_set": j_set, **case.params}
