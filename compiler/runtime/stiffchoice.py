"""Method auto's choice when DOPRI5 detects stiffness: a short CVODE trial against DOPRI5's cost.

Hairer's stiffness test says DOPRI5's step is limited by stability, not whether an implicit
method would do better: on lightly damped modes that the solution must resolve anyway (the
compliant gear meshes, docs/native.md) CVODE's BDF needs more and dearer steps. So at the
detection, CVODE is run from DOPRI5's state (same relations, tolerance and step bound) for
TRIAL_STEPS steps to get past its start at order 1, then TRIAL_STEPS more, and the cost per
simulated second of those (rhs calls, including the difference-quotient Jacobian's, plus
CVODE_STEP_COST per step) is compared with DOPRI5's at its current step (DOPRI5_STEP_COST
rhs calls per step). auto switches only where CVODE is cheaper. The trial changes nothing of
the run: kept, DOPRI5 goes on from where it stopped, as `method='DOPRI5'` would.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pshev_dsl.diagnostics import SimulationError

TRIAL_STEPS = 1000  # CVODE steps of each half of the trial (~5 ms on a 21-state model)
DOPRI5_STEP_COST = 6.0  # rhs calls per accepted DOPRI5 step (FSAL)
# Work of a CVODE step beyond its rhs calls (Newton solves, LU, history), in rhs calls:
# measured on the compliant plant (21 states, 0.5 s, no events): 4.69 us per CVODE step with
# 1.64 rhs calls, 1.18 us per rhs call for DOPRI5 (7.51 us per step with 6.34 calls).
CVODE_STEP_COST = 2.3


@dataclass(frozen=True)
class Trial:
    """What the trial measured at time t (costs in rhs calls per simulated second)."""
    t: float
    span: float  # simulated seconds of the measured half
    steps: int  # CVODE's steps in it
    cvode_cost: float
    dopri5_step: float
    dopri5_cost: float
    problem: str = ""  # why CVODE could not be measured ('' if it was)
    whole: bool = False  # the trial ended (segment end, event) in its start-up: all of it
    failed: str = ""  # CVODE's error in the trial ('' if none): DOPRI5 is kept

    @property
    def switch(self) -> bool:
        """CVODE measured cheaper, or not measurable (the stiffness test decides, as before);
        never when CVODE failed in the trial."""
        if self.failed:
            return False
        return bool(self.problem) or self.cvode_cost < self.dopri5_cost

    def text(self) -> str:
        if self.failed:
            return f"a CVODE trial from there failed ({self.failed})"
        if self.problem:
            return f"a CVODE trial from there could not be measured ({self.problem})"
        return (f"a CVODE trial from there cost {self.cvode_cost:.3g} rhs calls per simulated "
                f"second ({self.steps} steps over {self.span:.3g} s"
                f"{'' if self.whole else ' after its start-up'}), "
                f"DOPRI5 at its step {self.dopri5_step:.3g} s {self.dopri5_cost:.3g}")


def trial(integration, solver) -> Trial:
    """Run CVODE from the DOPRI5 solver's state and compare the costs (see the docstring)."""
    from compiler.runtime import cvode
    from compiler.runtime.native_solver import BUDGET

    t0, h = float(solver.t), float(solver.h or 0.0)
    dopri5 = DOPRI5_STEP_COST / h if h > 0 else float("inf")
    native = integration.opts.get("native")
    problem = cvode.problem(native)
    if problem:
        return Trial(t0, 0.0, 0, 0.0, h, dopri5, problem)
    tol = integration.opts["tolerance"]
    try:
        cv = cvode.CVodeSolver(native, integration.events, t0, np.array(solver.y, dtype=float),
                               solver.t_bound, tol,
                               tol * np.asarray(integration.c.state_nominals),
                               max_step=solver.max_step, eps=solver.eps)
        none, out = np.empty(0), np.empty((1, len(solver.y)))
        status = cv.run(none, 0, out, TRIAL_STEPS)
        t1, steps1, rhs1 = cv.t, cv.steps, cv.nfev
        if status != BUDGET:  # the segment's end or an event within the start-up: all of it
            t1, steps1, rhs1 = t0, 0, 0
        else:
            cv.run(none, 0, out, TRIAL_STEPS)
    except SimulationError as e:
        return Trial(t0, 0.0, 0, 0.0, h, dopri5, failed=str(e))
    span, steps = cv.t - t1, cv.steps - steps1
    if not span > 0:
        return Trial(t0, 0.0, steps, 0.0, h, dopri5, "it did not advance")
    cost = (cv.nfev - rhs1 + CVODE_STEP_COST * steps) / span
    return Trial(t0, span, steps, cost, h, dopri5, whole=steps1 == 0)
