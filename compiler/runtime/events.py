"""Relations frozen between events: their values, event iteration, time events, root location.

Each relation `lhs op rhs` outside noEvent has a slot in the knowns vector that the compiled
functions read; between events the slot is frozen, so the right-hand side stays smooth.
* state events: after every accepted step the crossing functions g = lhs - rhs are evaluated
  at the step end; a relation whose truth differs from its frozen value crossed inside the
  step, and the crossing is located on the solver's dense output (Illinois false position,
  down to ~1e-12 relative in time, far below the integrator's tolerance);
* time events: relations linear in time (`time >= T`, sources' start times) are hit exactly:
  integration segments end at the next event time;
* event iteration: at an event the relations are re-evaluated with the new values bound until
  none changes (capped; past the cap a SimulationError names the relations that kept
  changing and the time).
The hybrid half (discrete variables, when-clauses, pre, sample clocks) extends this class.
"""
from __future__ import annotations

import math

from pshev_dsl.diagnostics import SimulationError

MAX_ITERATIONS = 50
MAX_EVENTS = 100_000
SIMULTANEOUS = 1e-10  # relative time within which located crossings are one event
_OPS = {"<": lambda g: g < 0, "<=": lambda g: g <= 0, ">": lambda g: g > 0,
        ">=": lambda g: g >= 0}


def _after(t: float) -> float:
    """A time just after t (for relations that change right after a time event)."""
    return t + 1e-13 * max(1.0, abs(t))


class Events:
    """The knowns vector, the functions bound to it, and the relations' frozen values."""

    def __init__(self, compiled, knowns: list):
        self.c = compiled
        self.knowns = [float(v) for v in knowns]
        self.slots = compiled.relation_slots
        self.tests = [_OPS[op] for op in compiled.relation_ops]
        self.state_relations = [k for k, is_time in enumerate(compiled.relation_is_time)
                                if not is_time]
        self.state_events = 0
        self.time_events = 0
        self.binder = compiled.binder(self.knowns)  # parameters fixed for the run
        self.fns = self.binder(self.knowns)

    @property
    def any(self) -> bool:
        return bool(self.slots)

    def values(self) -> list:
        return [self.knowns[s] != 0.0 for s in self.slots]

    def truth(self, g) -> list:
        return [test(v) for test, v in zip(self.tests, g)]

    def rebind(self) -> None:
        self.fns = self.binder(self.knowns)

    def set_values(self, values) -> bool:
        """Freeze new relation values; rebind if any changed."""
        changed = False
        for s, v in zip(self.slots, values):
            if (self.knowns[s] != 0.0) != v:
                self.knowns[s] = 1.0 if v else 0.0
                changed = True
        if changed:
            self.rebind()
        return changed

    def set_initial(self, value: bool) -> None:
        """initial() is true during initialization only."""
        s = self.c.initial_slot
        if s >= 0 and (self.knowns[s] != 0.0) != value:
            self.knowns[s] = 1.0 if value else 0.0
            self.rebind()

    def evaluate(self, t, x, time_event: bool = False) -> list:
        values = self.truth(self.fns["crossings"](t, x))
        if time_event:  # time relations take their value from just after t
            later = self.truth(self.fns["crossings"](_after(t), x))
            for k, is_time in enumerate(self.c.relation_is_time):
                if is_time:
                    values[k] = later[k]
        return values

    def settle(self, t, x, time_event: bool = False) -> bool:
        """Event iteration at (t, x): re-evaluate relations until none changes."""
        if not self.any:
            return False
        changed_any = False
        history = []
        for _ in range(MAX_ITERATIONS):
            values = self.evaluate(t, x, time_event)
            if not self.set_values(values):
                return changed_any
            changed_any = True
            history.append(values)
        flipping = sorted({self.c.relation_names[k] for a, b in zip(history, history[1:])
                           for k in range(len(a)) if a[k] != b[k]})
        raise SimulationError(f"event iteration did not settle at time {t:.10g}: the relations "
                              f"{', '.join(flipping)} keep changing ({MAX_ITERATIONS} iterations)")

    def next_time_event(self, t: float) -> float:
        """The earliest time event after t (inf if none). A relation linear in time changes
        its value exactly once, at its event time."""
        if not self.any:
            return math.inf
        return min((T for T in self.fns["time_events"]() if T is not None and T > t),
                   default=math.inf)

    def crossed(self, t, x) -> list:
        """State relations whose truth at (t, x) differs from their frozen value."""
        if not self.state_relations:
            return []
        now = self.truth(self.fns["crossings"](t, x))
        frozen = self.values()
        return [k for k in self.state_relations if now[k] != frozen[k]]

    def locate(self, dense, a: float, b: float, ks) -> float:
        """Earliest time in (a, b] at which one of the relations `ks` changes; relations that
        change within SIMULTANEOUS of it (two crossing functions with the same root, one
        located a rounding error later) change in the same event: its time is the latest of
        their roots."""
        frozen = self.values()
        roots = [self._locate_one(dense, a, b, k, frozen[k]) for k in ks]
        first = min(roots, default=b)
        window = SIMULTANEOUS * max(1.0, abs(first))
        best = max(r for r in roots if r <= first + window) if roots else b
        self.state_events += 1
        if self.state_events + self.time_events > MAX_EVENTS:
            raise SimulationError(f"more than {MAX_EVENTS} events by time {best:.10g}; the "
                                  f"model may chatter (relations: {', '.join(self.c.relation_names)})")
        return best

    def _locate_one(self, dense, a, b, k, frozen) -> float:
        native = getattr(dense, "locate", None)  # the native solver's compiled search
        if native is not None:
            t = native(a, b, k, frozen)
            if t == t:  # NaN: the crossing function failed; Python says where and why
                return t
        crossings, test = self.fns["crossings"], self.tests[k]
        g = lambda t: crossings(t, dense(t))[k]
        ga, gb = g(a), g(b)
        side = 0
        tol = 1e-12 * max(1.0, abs(b))
        for _ in range(200):
            if b - a <= tol:
                break
            m = b - gb * (b - a) / (gb - ga) if gb != ga else 0.5 * (a + b)
            if not (a < m < b):
                m = 0.5 * (a + b)
            gm = g(m)
            if test(gm) == frozen:
                a, ga = m, gm
                if side == -1:
                    gb *= 0.5  # Illinois: keep the stale end from stalling the iteration
                side = -1
            else:
                b, gb = m, gm
                if side == 1:
                    ga *= 0.5
                side = 1
        return b
