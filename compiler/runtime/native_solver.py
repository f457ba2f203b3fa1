"""The native integrator as the runtime drives it: many steps per call, events handed back.

`NativeSolver` has the attributes of scipy's OdeSolver that the integration loop reads
(t, y, t_old, t_bound, status, step_size, nfev, njev, nlu, dense_output()), but instead of
step() it has run(): the compiled Dormand-Prince 5(4) loop of dopri5.py integrates until
the segment end, a relation change, a failure or a step budget, and fills the output points
it passes. A relation change comes back with the last step's dense output, on which
events.py locates the event as for scipy's solvers (the search itself runs compiled:
dense_output().locate, dopri5.locate). The loop is numba's (dopri5.py) or, for the C back
end, the model library's (cbackend.CModel, the same functions and contract).
"""
from __future__ import annotations

import math

import numpy as np

from pshev_dsl.diagnostics import SimulationError

STEPS_PER_CALL = 4000  # accepted steps per native call (progress bar updates in between)
OPS = {"<": 0, "<=": 1, ">": 2, ">=": 3}
DONE, CROSSED, BUDGET, STIFF = 0, 1, 2, 3


class CompiledSolver:
    """What the compiled solvers share (NativeSolver here, cvode.CVodeSolver): the relations'
    arrays, the counters, the step size, the knowns of the current binding."""

    def _setup(self, events, n, first_step, max_step, eps) -> None:
        self.events, self.c = events, events.c
        self.ops = np.array([OPS[op] for op in self.c.relation_ops] or [0], dtype=np.int64)
        self.watch = np.array(getattr(events, "state_relations", []), dtype=np.int64)
        self.frozen = np.zeros(max(1, len(self.c.relation_slots)), dtype=np.int64)
        self.info = np.zeros(11)
        self.eps, self.max_step = float(eps), float(max_step)
        self.nfev = self.njev = self.nlu = self.steps = self.rejected = 0
        self.h = float(first_step or 0.0)
        self._fns = None

    @property
    def step_size(self):
        return self.h or None

    def reset(self, t, x, t_bound) -> None:
        """Start again at (t, x) (after an event), keeping the step size."""
        self.t, self.y, self.t_old = float(t), np.array(x, dtype=float), None
        self.t_bound, self.status = float(t_bound), "running"

    def refresh(self) -> None:
        """The knowns array and the frozen relation values of the current binding."""
        fns = self.events.fns
        if fns is not self._fns:  # a rebind: new knowns
            self._fns = fns
            self.k = np.array(fns["native_knowns"](), dtype=float)
        # relation values can change without a rebind (read by when-conditions only)
        self.frozen[:len(self.c.relation_slots)] = self.events.values()

    def _count(self, info) -> None:
        """Position, next output index and counters from a run's info array."""
        self.t, self.t_old, self.j = float(info[0]), float(info[2]), int(info[3])
        self.steps += int(info[4])
        self.rejected += int(info[5])
        self.nfev += int(info[6])


class NativeSolver(CompiledSolver):
    def __init__(self, functions, events, t0, x0, t_bound, rtol, atol, first_step=None,
                 stiff_check=False, eps=0.0, max_step=math.inf):
        # the loop: the numba one (dopri5.py), or a C library's (cbackend.CModel: `functions`
        # is the library, whose own rhs and crossings are inside)
        self.loop = getattr(functions, "loop", None) or _numba_loop()
        self.integrate, self.dense = self.loop.integrate, self.loop.dense_eval
        self.rhs, self.crossings = getattr(functions, "functions", functions)
        n = len(x0)
        self._setup(events, n, first_step, max_step, eps)
        self.rtol = float(rtol)
        self.atol = np.ascontiguousarray(np.broadcast_to(np.asarray(atol, float), (n,)))
        self.work = np.zeros((self.loop.WORK_ROWS, n))
        self.g = np.zeros(max(1, len(self.c.relation_names)))
        self.stiff_check = int(bool(stiff_check))
        self.reset(t0, x0, t_bound)

    def run(self, times, j: int, out) -> int:
        """Integrate on from self.t; fill out[j:...] at the output times passed. Returns the
        status (DONE, CROSSED, BUDGET, STIFF) and leaves the next output index in self.j."""
        self.refresh()
        info = self.info
        status = self.integrate(self.rhs, self.crossings, self.t, self.y, self.t_bound,
                                self.k, self.rtol, self.atol, self.h, self.max_step, times,
                                j, out,
                                self.frozen, self.watch, self.ops, self.eps, STEPS_PER_CALL,
                                self.stiff_check, self.work, info)
        self._count(info)
        self.h = float(info[1])
        if status < 0:
            raise self.failure(status)
        if status == DONE:
            self.status = "finished"
        return int(status)

    def failure(self, status) -> SimulationError:
        code, t = int(self.info[7]), float(self.info[8])
        if status == -2:
            return SimulationError(f"the integrator DOPRI5 failed at time {t:.10g}: the step "
                                   "size became too small (the model may be stiff: try LSODA)")
        if code > 0 and code <= len(self.c.systems):
            from compiler.runtime.support import singular

            return singular(self.c.systems[code - 1], t)
        return SimulationError(f"evaluating the model failed after time {self.t:.10g}: a "
                               f"derivative is not finite (NaN or inf) near time {t:.10g}")

    def dense_output(self):
        """The last step's interpolant: t -> state (n,), or array (m,) -> (n, m); with
        `.locate(a, b, relation, frozen)`, the crossing search on it in compiled code."""
        locate = self.loop.locate
        work, t_old, h = self.work.copy(), self.t_old, self.t - self.t_old
        y, k, g, ops = np.empty(work.shape[1]), self.k, self.g, self.ops

        def at(t):
            ts = np.atleast_1d(np.asarray(t, dtype=float))
            states = self.dense(work, t_old, h, ts)
            return states[0] if np.ndim(t) == 0 else states.T

        at.locate = lambda a, b, i, frozen: locate(
            self.crossings, work, t_old, h, k, g, y, i, frozen, ops[i], a, b)
        return at


def _numba_loop():
    from compiler.runtime import dopri5

    return dopri5
