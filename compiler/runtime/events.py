"""Relations frozen between events: their values, event iteration, time events, root location.

Each relation `lhs op rhs` outside noEvent has a slot in the knowns vector that the compiled
functions read; between events the slot is frozen, so the right-hand side stays smooth.
* state events: after every accepted step the crossing functions g = lhs - rhs are evaluated
  at the step end and at INTERIOR points of the step's dense output; a relation whose truth
  differs from its frozen value there crossed inside the step, and the crossing is located on the solver's dense output (Illinois false position,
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
from compiler.runtime import delays
from compiler.runtime.failures import model_failure

MAX_ITERATIONS = 50
MAX_EVENTS = 100_000
SIMULTANEOUS = 1e-10  # relative time within which located crossings are one event
# Fractions of each accepted step at which the state relations are checked on the dense
# output, besides its end (as dopri5.INTERIOR): a relation true only inside one step (a
# narrow pulse, a ball's short flight) would otherwise go unseen.
INTERIOR = (0.25, 0.5, 0.75)
# Zeno behaviour (event accumulation): the last ZENO_WINDOW intervals between crossings of
# one relation in one direction shrink geometrically (each ratio below ZENO_RATIO, the
# limit points extrapolated from both halves of the window agree), the last is shorter than
# the output interval, and their limit lies before the stop time. A bouncing ball without a
# rule for its rest would otherwise fall through the floor once its flights got shorter than
# the integrator resolves.
ZENO_WINDOW = 10
ZENO_RATIO = 0.97
ZENO_AGREE = 0.05  # the two limits agree within this fraction of the window's span
# Chattering (a sliding mode, der(x) = if x > 0 then -1 else 1): ZENO_WINDOW + 1 intervals
# in a row between crossings of one relation in one direction below CHATTER*max(1, |t|)
# seconds (the integrator's resolution, far below any switching a model means: 1e-9 s is a
# GHz). It stopped only at MAX_EVENTS before, after a minute of 1e-12 s events.
CHATTER = 1e-9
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
        self.crossing_times: dict = {}  # (relation, new truth) -> its last crossing times
        self.zeno_interval, self.zeno_stop = 0.0, math.inf  # set by the integration
        self.now = None  # the time of the event being handled (None: the start)
        try:
            self.binder = compiled.binder(self.knowns)  # parameters fixed for the run
        except (ArithmeticError, ValueError) as e:
            raise model_failure(compiled, e, "evaluating the model failed for these "
                                "parameter values") from None
        self.fns = self.bind_now()

    @property
    def any(self) -> bool:
        return bool(self.slots)

    def values(self) -> list:
        return [self.knowns[s] != 0.0 for s in self.slots]

    def truth(self, g) -> list:
        return [test(v) for test, v in zip(self.tests, g)]

    def rebind(self) -> None:
        self.fns = self.bind_now()

    def bind_now(self) -> dict:
        """The functions bound to the current knowns; a failure (a division by zero by a
        discrete value an event set) names the equation and the time."""
        try:
            return self.binder(self.knowns)
        except (ArithmeticError, ValueError) as e:
            when = "at the start" if self.now is None else f"at time {self.now:.10g}"
            raise model_failure(self.c, e, f"evaluating the model failed {when}") from None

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
        self.now = t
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
        kink = delays.next_breakpoint(t)  # where a delayed expression may have a kink
        if not self.any:
            return kink
        return min([T for T in self.fns["time_events"]() if T is not None and T > t] + [kink])

    def crossed(self, t, x) -> list:
        """State relations whose truth at (t, x) differs from their frozen value."""
        if not self.state_relations:
            return []
        now = self.truth(self.fns["crossings"](t, x))
        frozen = self.values()
        return [k for k in self.state_relations if now[k] != frozen[k]]

    def changed(self, t, x) -> list:
        """As crossed, without the checks a subclass adds at step ends."""
        return Events.crossed(self, t, x)

    def crossed_inside(self, dense, a: float, b: float):
        """The relations that differ from their frozen value at the first INTERIOR point of
        (a, b) where any does, and that point: (ks, t); ([], b) if none does."""
        if not self.state_relations or not b > a:
            return [], b
        ts = [a + f * (b - a) for f in INTERIOR]
        states = dense(ts).T
        for t, x in zip(ts, states):
            ks = self.changed(t, x)
            if ks:
                return ks, t
        return [], b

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
        for k, r in zip(ks, roots):
            if r <= first + window:
                self.zeno_check(k, not frozen[k], best)
        if self.state_events + self.time_events > MAX_EVENTS:
            changed = [self.relation_text(k) for k, r in zip(ks, roots) if r <= first + window]
            raise SimulationError(f"more than {MAX_EVENTS} events by time {best:.10g}; the "
                                  f"model may chatter: the last event changed "
                                  f"{'; '.join(changed) or 'no relation'}")
        return best

    def relation_text(self, k: int) -> str:
        texts = getattr(self.c, "relation_texts", ())
        return texts[k] if k < len(texts) else self.c.relation_names[k]

    def zeno_check(self, k: int, truth: bool, t: float) -> None:
        """Record relation k's crossing to `truth` at t; stop at event accumulation."""
        times = self.crossing_times.setdefault((k, truth), [])
        times.append(t)
        del times[:-ZENO_WINDOW - 2]
        if chattering(times):
            raise SimulationError(
                f"chattering (a sliding mode) at time {t:.10g}: the relation "
                f"{self.relation_text(k)} became {'true' if truth else 'false'} "
                f"{len(times)} times in {times[-1] - times[0]:.3g} s; the model needs a rule "
                "for the motion along the switching surface (hysteresis, a regularised switch "
                "in noEvent, or the sliding-mode equation itself)")
        limit = zeno_limit(times, self.zeno_interval)
        if limit is not None and limit < self.zeno_stop:
            d = times[-1] - times[-2]
            raise SimulationError(
                f"event accumulation (Zeno behaviour) at time {t:.10g}: the relation "
                f"{self.relation_text(k)} became {'true' if truth else 'false'} "
                f"{len(times)} times in the last {times[-1] - times[0]:.3g} s, at intervals "
                f"shrinking to {d:.3g} s, towards time {limit:.10g}; the model needs a rule "
                "for what happens there (e.g. a ball that stops bouncing when its speed "
                "is small)")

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


def chattering(times) -> bool:
    """The last ZENO_WINDOW + 1 intervals between crossings are all below the resolution
    CHATTER*max(1, |t|) (hybrid.c's zeno_trips holds the same rule)."""
    if len(times) < ZENO_WINDOW + 2:
        return False
    scale = CHATTER * max(1.0, abs(times[-1]))
    return all(0 <= b - a < scale for a, b in zip(times, times[1:]))


def zeno_limit(times, interval: float):
    """The time at which crossings at `times` accumulate (a geometric sequence of
    intervals, the last shorter than `interval`), or None when they do not."""
    if len(times) < ZENO_WINDOW + 2:
        return None
    d = [b - a for a, b in zip(times, times[1:])]
    if not 0 < d[-1] < interval or min(d) <= 0:
        return None
    q = [b / a for a, b in zip(d, d[1:])]
    if max(q) >= ZENO_RATIO:
        return None
    half = len(q) // 2
    q1, q2 = sum(q[:half]) / half, sum(q[half:]) / (len(q) - half)
    first = times[half + 1] + d[half] * q1 / (1 - q1)
    last = times[-1] + d[-1] * q2 / (1 - q2)
    if abs(first - last) > ZENO_AGREE * (last - times[0]):
        return None
    return last
