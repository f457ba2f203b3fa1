"""Consistent initial values: the states (and discrete values) that satisfy the initial equations.

The unknowns are the states, and the discrete variables that initial equations or an `initial
algorithm` set (count = integer(...), T0 = time); every other variable is computed from them
by the blocks. An initial equation of the form ``x - <knowns> = 0`` fixes its state directly.
The remaining equations are matched to the free states (structurally, by the states each
equation depends on through the blocks), then to the discrete variables they read. As the
tools do (OpenModelica, Dymola), an under-determined problem is completed with ``state =
start`` for the states no matching can determine (those with an explicit start attribute and
the higher stateSelect first), with a note; equations left over (a consistent over-determined
problem, such as fixed speeds on both sides of an ideal gear) are checked at the solution,
with a note, and are an error naming them when they do not hold. `strict` keeps both as
errors. The states are solved by a damped Newton iteration with a finite-difference Jacobian
from the start values; discrete values by a secant step per equation, in turns with it.
"""
from __future__ import annotations

import math

import numpy as np

from pshev_dsl.diagnostics import InitializationError, SimulationError, Span

MAX_ITER = 50
STEP_TOL = 1e-11  # relative Newton step that counts as converged
SINGULAR = 1e-12  # ratio of extreme singular values below which the system is singular
MIN_VECTOR_COLUMNS = 8  # from this many free states the Jacobian is built with numpy at once
VECTOR_BUDGET = 2_000_000  # output values per vectorised evaluation (bounds the memory)
REDUNDANT_TOL = 1e-8  # a left-over equation holds when |residual| <= this times its scale
DISCRETE_TOL = 1e-12  # a discrete initial equation holds when |residual| <= this (scaled)
MAX_SWEEPS = 20  # turns of discrete solve and Newton before giving up
SELECT_RANK = {"never": 0, "avoid": 1, "default": 2, "prefer": 3, "always": 4}


NOTE_PREFIXES = ("the initial conditions are", "start values not used")


def is_initialization_note(note: str) -> bool:
    """Whether a result's note comes from here (pshev check shows only these)."""
    return note.startswith(NOTE_PREFIXES)


class Initializer:
    def __init__(self, compiled, fns, t0: float, strict: bool = False, discrete=None):
        self.c = compiled
        self._fns = fns
        self.t0 = t0
        self.strict = strict
        self.discrete = discrete  # the hybrid runtime: knowns, layout.pre_pairs, rebind(), fns
        self.iterations = 0
        self.residual_calls = 0
        self.notes: list = []
        self.x_start = None  # the iteration's start instead of the start values (homotopy)

    @property
    def fns(self) -> dict:
        return self.discrete.fns if self.discrete is not None else self._fns

    # messages ----------------------------------------------------------------------------
    def eq(self, k: int) -> str:
        return self.c.init_texts[k]

    def span(self, k: int):
        s = self.c.init_spans[k] if k < len(self.c.init_spans) else None
        return Span(*s) if s else None

    def state_span(self, i: int):
        spans = self.c.state_spans
        return Span(*spans[i]) if i < len(spans) and spans[i] else None

    def states(self, idx) -> str:
        return ", ".join(self.c.state_names[i] for i in idx)

    def row_text(self, row) -> str:
        """An initial equation's text, or 'x = start (start value)' for a state's start row."""
        if isinstance(row, tuple):
            i = row[1]
            return f"{self.c.state_names[i]} = {float(self.fns['starts']()[i]):.6g} (start value)"
        return self.eq(row)

    # the problem -------------------------------------------------------------------------
    def run(self) -> np.ndarray:
        c = self.c
        x = np.array(self.fns["starts"]() if self.x_start is None else self.x_start,
                     dtype=float)
        required = len(c.init_texts) - len(getattr(c, "init_optional", ()))
        fixed, repeated = self.apply_direct(x, required)
        direct_eqs = {e for e, _ in c.init_direct}
        rest = [k for k in range(required) if k not in direct_eqs]
        free = [i for i in range(c.n_states) if i not in fixed]
        match = self.plan(rest, free)
        self.discrete_guesses(match)
        x = self.solve(x, match, fixed)
        self.check_redundant(x, match, fixed, repeated + [k for k in rest if k not in match])
        self.note_unused(x, self.lost(match))
        return x

    def lost(self, match) -> list:
        """Start rows that were tried but not used because other start rows took their
        unknowns (not those that initial equations determine: their starts are guesses)."""
        tried = getattr(self, "tried", ())
        chosen = {col: row for row, col in match.items() if row in set(tried)}
        out = []
        for row in tried:
            cols = [row[1]] if isinstance(row, tuple) else self.adj[row]
            if row not in match and cols and all(c in chosen for c in cols):
                out.append(row)
        return out

    def apply_direct(self, x, required: int) -> tuple[dict, list]:
        """Fix the states of `x - <knowns> = 0` equations; (state -> equation, equations
        that fix an already fixed state: checked later, or an error when strict)."""
        fixed: dict = {}
        repeated = []
        values = self.fns["init_direct"](self.t0)
        for (k, i), value in zip(self.c.init_direct, values):
            if k >= required:
                continue
            if i in fixed:
                if self.strict:
                    raise InitializationError(
                        f"the initial conditions are over-specified: both '{self.eq(fixed[i])}' "
                        f"and '{self.eq(k)}' fix the start value of {self.c.state_names[i]}",
                        self.span(k))
                repeated.append(k)
                continue
            fixed[i] = k
            x[i] = value
        return fixed, repeated

    def plan(self, rest, free) -> dict:
        """Row -> unknown. Rows: initial equations (indices), start candidates (optional
        equation indices, ('s', i) for a state's own start); unknowns: free states (indices)
        and discrete variables (('d', name)). Completes an under-determined problem with
        start values (or refuses, when strict)."""
        free_set = set(free)
        self.adj = {k: [i for i in self.c.init_dependencies[k] if i in free_set]
                    for k in range(len(self.c.init_texts))}
        match = _max_matching(rest, self.adj)
        if len(match) == len(rest) == len(free):  # the usual square problem
            self.blocks = _block_triangular(rest, self.adj, match)
            return match
        if self.strict:
            match = self.matching(rest, [], free)
            self.refuse([i for i in free if i not in set(match.values())],
                        [k for k in rest if k not in match])
        else:
            self.tried = self.candidates(free)
            match = self.matching(rest, self.tried, free)
            self.note_filled([r for r in match if r not in set(rest)])
        eqs = {k: i for k, i in match.items() if isinstance(k, int) and isinstance(i, int)}
        self.blocks = _block_triangular(list(eqs), self.adj, eqs)
        return match

    def candidates(self, free) -> list:
        """Start rows in the order they are tried: states with an explicit start, then
        differentiated variables with one that are not states, then states without
        (their default start); within each, the higher stateSelect first."""
        given = getattr(self.c, "state_init", ())
        rows = []
        for i in free:
            has, select = given[i] if i < len(given) else (False, "default")
            rows.append(((0 if has else 2, -SELECT_RANK.get(select, 2), i), ("s", i)))
        for k, select in getattr(self.c, "init_optional", ()):
            rows.append(((1, -SELECT_RANK.get(select, 2), k), k))
        return [row for _, row in sorted(rows)]

    def matching(self, rest, candidates, free) -> dict:
        """A maximum matching grown row by row with augmenting paths, so rows tried earlier
        stay matched (the greedy choice on a transversal matroid, hence the best by the
        order): the initial equations first, then the start candidates."""
        names = self.c.discrete_names
        discrete = getattr(self.c, "init_discrete", ()) or ((),) * len(self.c.init_texts)
        free_set = set(free)
        adj = {k: self.adj[k] + [("d", n) for n in discrete[k] if n in names] for k in rest}
        for row in candidates:
            adj[row] = [row[1]] if isinstance(row, tuple) else \
                [i for i in self.adj[row] if i in free_set]
        owner: dict = {}  # unknown -> row
        match: dict = {}  # row -> unknown
        for row in [*rest, *candidates]:
            _augment(row, adj, owner, match)
        return match

    def refuse(self, undetermined, extra) -> None:
        """Today's errors, kept for --strict-init."""
        if undetermined:
            raise InitializationError(
                "the initial conditions are under-specified: nothing determines the start "
                f"value{'s' * (len(undetermined) > 1)} of {self.states(undetermined)}",
                self.state_span(undetermined[0]),
                ("give them `fixed = true` start values or add initial equations",))
        if extra:
            involved = sorted({i for k in extra for i in self.c.init_dependencies[k]})
            what = (f"they involve {self.states(involved)}, already determined by the other "
                    "initial conditions") if involved else "they involve no state"
            raise InitializationError(
                f"the initial conditions are over-specified: {len(extra)} initial "
                f"equation{'s' * (len(extra) > 1)} too many: "
                + "; ".join(f"'{self.eq(k)}'" for k in extra),
                self.span(extra[0]), (what,))

    def note_filled(self, rows) -> None:
        if not rows:
            return
        starts = self.fns["starts"]()
        given = getattr(self.c, "state_init", ())
        parts = []
        for row in rows:
            if not isinstance(row, tuple):
                parts.append(self.eq(row).replace(" (start value)", "")
                             + " (the start of a variable that is not a state)")
                continue
            i = row[1]
            default = i < len(given) and not given[i][0]
            parts.append(f"{self.c.state_names[i]} = {float(starts[i]):.6g}"
                         + (" (no start given: the default)" if default else ""))
        self.notes.append(
            "the initial conditions are under-specified; as OpenModelica and Dymola do, start "
            f"values complete them: {', '.join(parts)} (set `fixed = true` to make this "
            "explicit, or use --strict-init to refuse)")

    def discrete_guesses(self, match) -> None:
        """Discrete variables declared `fixed = false` (Integer and Boolean parameters so
        declared among them) that no initial equation determines keep their start value:
        a note, as for the states, or the error of --strict-init."""
        taken = {u[1] for u in match.values() if isinstance(u, tuple) and u[0] == "d"}
        left = [n for n in getattr(self.c, "discrete_free", ()) if n not in taken]
        if not left:
            return
        starts = dict(zip(self.c.discrete_names, self.c.discrete_starts))
        shown = ", ".join(f"{n} = {float(starts.get(n, 0.0)):.6g}" for n in left)
        if self.strict:
            raise InitializationError(
                "the initial conditions are under-specified: nothing determines the "
                f"value{'s' * (len(left) > 1)} of {', '.join(left)} (declared with "
                "fixed = false)", None, ("add initial equations for them, or drop "
                                         "`fixed = false` to start them at their start values",))
        self.notes.append(
            "the initial conditions are under-specified; no initial equation determines "
            + ("these variables declared with fixed = false, so their start values are"
               if len(left) > 1 else "this variable declared with fixed = false, so its "
               "start value is") + f" used: {shown} (add initial equations "
            "for them, or use --strict-init to refuse)")

    def note_unused(self, x, rows) -> None:
        """Explicit start values that could not be used and differ from the initial values
        (they contradict the starts used, e.g. starts on both sides of a gear)."""
        eqs = [k for k in rows if not isinstance(k, tuple)]
        r = dict(zip(eqs, self.residuals(x, eqs))) if eqs else {}
        parts = [p for p in (self.unused_text(x, row, r) for row in rows) if p]
        if parts:
            self.notes.append("start values not used, as they contradict the start values used: "
                              + ", ".join(parts))

    def unused_text(self, x, row, residuals) -> str:
        """'name (start s, initial value v)' when the start differs, else ''."""
        if isinstance(row, tuple):
            i, given = row[1], getattr(self.c, "state_init", ())
            start = float(self.fns["starts"]()[i])
            if i < len(given) and given[i][0] and abs(x[i] - start) > REDUNDANT_TOL * \
                    max(1.0, abs(x[i])):
                return f"{self.c.state_names[i]} (start {start:.6g}, initial value {x[i]:.6g})"
            return ""
        name, _, start = self.eq(row).replace(" (start value)", "").partition(" = ")
        try:
            value = float(start)
        except ValueError:  # a parameter expression: the difference says enough
            value = None
        r = residuals[row]
        if abs(r) <= REDUNDANT_TOL * max(1.0, abs(value or 0.0)):
            return ""
        return f"{name} (start {start}, initial value " + (
            f"{value + r:.6g})" if value is not None else f"differs by {r:.6g})")

    # solving -----------------------------------------------------------------------------
    def solve(self, x, match, fixed) -> np.ndarray:
        """Discrete unknowns (secant steps) and states (Newton) in turns until both hold;
        a state matched to its own start row keeps its start."""
        for row, i in match.items():
            if isinstance(row, tuple):
                fixed[i] = row
        rows = [k for k, col in match.items() if isinstance(col, int) and isinstance(k, int)]
        free = [match[k] for k in rows]
        discrete = [(k, col[1]) for k, col in match.items() if not isinstance(col, int)]
        if discrete and self.discrete is None:
            raise InitializationError(  # a compiler invariant: discrete => hybrid runtime
                "initial equations set discrete variables, but the model has no hybrid part")
        for sweep in range(MAX_SWEEPS):
            moved = self.solve_discrete(x, discrete)
            if sweep and not moved:
                return x
            if free:
                x = self.newton(x, rows, free)
            if not discrete:
                return x
        self.fail(x, self.residuals(x, [k for k, _ in discrete]), [k for k, _ in discrete],
                  f"the discrete and continuous initial values do not settle in {MAX_SWEEPS} "
                  "turns")

    def solve_discrete(self, x, pairs) -> bool:
        """Gauss-Seidel over the equations that set discrete variables (in equation order, as
        an initial algorithm runs), a secant step each; True if a value moved."""
        moved = False
        for _ in range(MAX_ITER):
            stepped = False
            for k, name in pairs:
                r = self.residuals(x, [k])[0]
                slot = self.slot(name)
                value = self.discrete.knowns[slot]
                if abs(r) <= DISCRETE_TOL * max(1.0, abs(value)):
                    continue
                self.set_discrete(slot, value + 1.0)
                slope = self.residuals(x, [k])[0] - r
                if not (math.isfinite(slope) and slope != 0.0):
                    self.set_discrete(slot, value)
                    self.fail(x, np.array([r]), [k], f"the equation does not depend on {name}")
                self.set_discrete(slot, value - r / slope)
                stepped = moved = True
            if not stepped:
                return moved
        r = self.residuals(x, [k for k, _ in pairs])
        self.fail(x, r, [k for k, _ in pairs], "the discrete initial equations do not settle")

    def slot(self, name: str) -> int:
        return len(self.c.parameter_names) + self.c.discrete_names.index(name)

    def set_discrete(self, slot: int, value: float) -> None:
        """A discrete value, and its pre value (when-clauses are inactive at initialization,
        so v = pre(v)); then the continuous functions are bound to it."""
        d = self.discrete.knowns
        d[slot] = float(value)
        for p, v in self.discrete.layout.pre_pairs:
            if v == slot:
                d[p] = d[slot]
        self.discrete.rebind()

    def check_redundant(self, x, match, fixed, extra) -> None:
        """Equations no unknown was left for must hold at the solution (within a tolerance
        scaled by the values of the states they involve)."""
        if not extra:
            return
        r = self.residuals(x, extra)
        deps = self.c.init_dependencies
        bad = [j for j, k in enumerate(extra) if not abs(r[j]) <= REDUNDANT_TOL * max(
            [1.0] + [abs(x[i]) for i in deps[k]] + [self.c.state_nominals[i] for i in deps[k]])]
        if bad:
            self.inconsistent(x, [extra[j] for j in bad], [r[j] for j in bad], match, fixed)
        self.notes.append(
            f"the initial conditions are over-determined but consistent: "
            + "; ".join(f"'{self.eq(k)}' (residual {r[j]:.2g})" for j, k in enumerate(extra))
            + " also hold at the initial point")

    def inconsistent(self, x, eqs, res, match, fixed):
        by_state = {**{i: k for i, k in fixed.items()},
                    **{col: k for k, col in match.items() if isinstance(col, int)}}
        others = sorted({by_state[i] for k in eqs for i in self.c.init_dependencies[k]
                         if i in by_state} - set(eqs), key=repr)
        involved = sorted({i for k in eqs for i in self.c.init_dependencies[k]})
        raise InitializationError(
            "the initial conditions are inconsistent: "
            + "; ".join(f"'{self.eq(k)}' does not hold (residual {r:.6g})"
                        for k, r in zip(eqs, res))
            + (" when " + " and ".join(f"'{self.row_text(k)}'" for k in others)
               + (" hold" if len(others) > 1 else " holds") if others else ""),
            self.span(eqs[0]),
            (("at the initial point " + ", ".join(f"{self.c.state_names[i]} = {x[i]:.6g}"
                                                  for i in involved),) if involved else ())
            + ("remove one of these conditions or make them agree",))

    # Newton ------------------------------------------------------------------------------
    def residuals(self, x, rest) -> np.ndarray:
        self.residual_calls += 1
        try:
            r = self.fns["init_residuals"](self.t0, x)
        except (ArithmeticError, ValueError) as e:
            raise InitializationError(
                f"evaluating the model for initialization failed ({e}) with "
                + ", ".join(f"{n} = {v:.6g}" for n, v in zip(self.c.state_names, x))) from None
        return np.array([r[k] for k in rest], dtype=float)

    def jacobian(self, x, rest, free, r0) -> np.ndarray:
        """Forward differences, one column per free state; with numpy over many state
        vectors at once where the generated code allows (init_residuals_many). The steps
        are powers of two and exactly representable at x (fd_steps)."""
        h = fd_steps(x, free, self.c.state_nominals)
        many = self.fns.get("init_residuals_many")
        if many is not None and len(free) >= MIN_VECTOR_COLUMNS:
            J = self.jacobian_many(many, x, rest, free, r0, h)
            if J is not None:
                return J
        J = np.empty((len(rest), len(free)))
        for col, i in enumerate(free):
            xp = x.copy()
            xp[i] += h[col]
            J[:, col] = (self.residuals(xp, rest) - r0) / h[col]
        return J

    def jacobian_many(self, many, x, rest, free, r0, h):
        width = max(1, VECTOR_BUDGET // max(1, len(self.c.output_names)))
        J = np.empty((len(rest), len(free)))
        for a in range(0, len(free), width):
            cols = np.arange(a, min(a + width, len(free)))
            X = np.repeat(x[None, :], len(cols), axis=0)
            X[np.arange(len(cols)), np.asarray(free)[cols]] += h[cols]
            with np.errstate(all="ignore"):
                out = many(np.full(len(cols), self.t0), X)
            if out is None:
                return None
            self.residual_calls += 1
            R = np.array([np.broadcast_to(out[k], (len(cols),)) for k in rest], dtype=float)
            J[:, cols] = (R - r0[:, None]) / h[cols]
        return J if np.all(np.isfinite(J)) else None

    def newton(self, x, rest, free) -> np.ndarray:
        """Damped Newton; the finite-difference Jacobian is kept while it contracts well
        (a linear system then costs one Jacobian), and refreshed when it does not."""
        free = list(free)
        nominal = np.array([self.c.state_nominals[i] for i in free])
        r = self.residuals(x, rest)
        J = lu = None
        for it in range(MAX_ITER):
            self.iterations = it + 1
            if not np.all(np.isfinite(r)):
                self.fail(x, r, rest, "the residuals are not finite")
            if lu is None:
                J = self.jacobian(x, rest, free, r)
                lu = self.factor(J, rest, free)
            dz = lu(r)
            norm = float(np.max(np.abs(r)))
            x, r, step = self.damped_step(x, r, dz, rest, free)
            if np.all(np.abs(step) <= STEP_TOL * np.maximum(np.abs(x[free]), nominal)):
                return x
            if np.max(np.abs(r)) == 0.0:
                return x
            if not float(np.max(np.abs(r))) < 0.25 * norm:
                lu = None  # slow contraction: a fresh Jacobian next time
        self.fail(x, r, rest, f"no convergence in {MAX_ITER} damped Newton iterations")

    def factor(self, J, rest, free):
        """A solver for J dz = r by blocks in block-lower-triangular order (the structure of
        the initial equations); a singular block is analysed (SVD) and reported."""
        if J.size == 0:
            return lambda r: np.zeros(0)
        row_at = {k: i for i, k in enumerate(rest)}
        col_at = {c: j for j, c in enumerate(free)}
        rows = [row_at[k] for b_rows, _ in self.blocks for k in b_rows]
        cols = [col_at[c] for _, b_cols in self.blocks for c in b_cols]
        P = J[np.ix_(rows, cols)]
        bounds, a = [], 0
        for b_rows, _ in self.blocks:
            b = a + len(b_rows)
            block = P[a:b, a:b]
            if not np.all(np.isfinite(block)) or _singular(block):
                self.check_regular(block, [rest[rows[i]] for i in range(a, b)],
                                   [free[cols[j]] for j in range(a, b)])
            bounds.append((a, b))
            a = b

        def solve(r):
            rp = r[rows]
            zp = np.empty(len(cols))
            for a, b in bounds:
                rhs = rp[a:b] - P[a:b, :a] @ zp[:a] if a else rp[a:b]
                zp[a:b] = rhs / P[a, a] if b - a == 1 else np.linalg.solve(P[a:b, a:b], rhs)
            dz = np.empty(len(cols))
            dz[cols] = zp
            return dz

        return solve

    def damped_step(self, x, r, dz, rest, free):
        norm = float(np.max(np.abs(r)))
        lam = 1.0
        while True:
            xn = x.copy()
            xn[free] = x[free] - lam * dz
            rn = self.residuals(xn, rest)
            nn = float(np.max(np.abs(rn))) if np.all(np.isfinite(rn)) else math.inf
            if nn < (1 - 1e-4 * lam) * norm or lam < 1e-4 or norm == 0.0:
                if not math.isfinite(nn):
                    self.fail(xn, rn, rest, "the residuals are not finite")
                return xn, rn, lam * dz
            lam *= 0.5

    def check_regular(self, J, rest, free) -> None:
        if J.size == 0:
            return
        u, s, vt = np.linalg.svd(J)
        if s[0] == 0.0 or s[-1] / s[0] < SINGULAR:
            null = vt[-1]
            states = [free[j] for j in np.flatnonzero(np.abs(null) > 0.1 * np.max(np.abs(null)))]
            left = u[:, -1]
            eqs = [rest[k] for k in np.flatnonzero(np.abs(left) > 0.1 * np.max(np.abs(left)))]
            raise InitializationError(
                "the initial equations are singular at the start values: they do not determine "
                f"{self.states(states)}", self.span(eqs[0]) if eqs else None,
                tuple(f"equation: {self.eq(k)}" for k in eqs))

    def fail(self, x, r, rest, why: str):
        order = np.argsort(-np.abs(r))[:3]
        worst = "; ".join(f"'{self.eq(rest[k])}' (residual {r[k]:.3g})" for k in order)
        raise InitializationError(
            f"initialization failed: {why}; largest residuals: {worst}",
            self.span(rest[order[0]]) if len(order) else None,
            ("last iterate: " + ", ".join(f"{n} = {v:.6g}" for n, v in
                                          zip(self.c.state_names, x)),))


def fd_steps(x, free, nominals) -> np.ndarray:
    """Forward-difference steps for the free states: about 1e-7 of max(|x|, nominal), as a
    power of two, taken as the difference (x + h) - x that the perturbed state really has
    (Numerical Recipes, section 5.7). A residual that is linear in a state with a dyadic
    coefficient (a rigid offset, a length L/2) then has an exact difference quotient, and
    Newton lands on the exact root where it is representable: InitialConditions' spring at
    rest gets s_rel = 4, not 4 - 4e-16 (which left a force of 5e-14 N in the result)."""
    h = np.array([2.0 ** round(math.log2(1e-7 * max(abs(x[i]), nominals[i]) or 1e-7))
                  for i in free])
    xs = np.asarray([x[i] for i in free], dtype=float)
    return (xs + h) - xs


def _max_matching(rows, adj) -> dict:
    """Maximum bipartite matching row -> column: greedy, then augmenting paths (iterative)."""
    owner: dict = {}  # column -> row
    match: dict = {}  # row -> column
    for row in rows:
        for col in adj[row]:
            if col not in owner:
                owner[col], match[row] = row, col
                break
    for row in rows:
        if row not in match:
            _augment(row, adj, owner, match)
    return match


def _singular(block) -> bool:
    """Numerically singular (small blocks by their singular values, large ones by a solve)."""
    scale = np.max(np.abs(block))
    if scale == 0.0:
        return True
    if len(block) <= 64:
        s = np.linalg.svd(block, compute_uv=False)
        return s[-1] <= SINGULAR * s[0]
    try:
        np.linalg.solve(block, np.ones(len(block)))
    except np.linalg.LinAlgError:
        return True
    return False


def _block_triangular(rows, adj, match) -> list:
    """Blocks [(rows, columns)] of the matched system in solving order (Tarjan's strongly
    connected components, iteratively): a block needs only the columns of earlier blocks."""
    owner = {c: r for r, c in match.items()}
    succ = {r: [owner[c] for c in adj[r] if c in owner and owner[c] != r] for r in rows}
    index, low, on_stack, stack, blocks = {}, {}, set(), [], []
    counter = 0
    for root in rows:
        if root in index:
            continue
        work = [(root, iter(succ[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, it = work[-1]
            for nxt in it:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(succ[nxt])))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        r = stack.pop()
                        on_stack.discard(r)
                        comp.append(r)
                        if r == node:
                            break
                    blocks.append((comp, [match[r] for r in comp]))
    return blocks


def _augment(root, adj, owner, match) -> bool:
    """Find an augmenting path from an unmatched row by depth-first search (no recursion)."""
    seen = set()
    stack = [(root, iter(adj[root]))]
    parent = {}  # column -> row that reached it
    while stack:
        row, cols = stack[-1]
        for col in cols:
            if col in seen:
                continue
            seen.add(col)
            parent[col] = row
            if col not in owner:  # free column: flip the path back to the root
                while True:
                    r = parent[col]
                    previous = match.get(r)
                    owner[col], match[r] = r, col
                    if r == root:
                        return True
                    col = previous
            stack.append((owner[col], iter(adj[owner[col]])))
            break
        else:
            stack.pop()
    return False


def initialize(compiled, fns, t0: float, strict: bool = False,
               discrete=None) -> tuple[np.ndarray, dict]:
    """Consistent initial states at t0 and statistics (iterations, residual calls, and the
    notes under 'init_notes'). `strict`: an under- or over-determined initial problem is an
    error. `discrete`: the hybrid runtime, whose discrete values initial equations may set."""
    if getattr(compiled, "has_homotopy", False):
        x, init = _homotopy_first(compiled, fns, t0, strict, discrete)
    else:
        init = Initializer(compiled, fns, t0, strict, discrete)
        x = _run(init)
    return x, {"init_iterations": init.iterations, "init_residual_calls": init.residual_calls,
               "init_notes": init.notes}


def _homotopy_first(compiled, fns, t0, strict, discrete):
    """With homotopy() in the model the initialization follows its path from the simplified
    problem, as Dymola does: of several solutions of the actual problem (a Schmitt trigger's
    two saturations and its unstable middle) it finds the one the simplified model leads to.
    Where the path fails, the actual problem is solved from the start values."""
    try:
        return homotopy_initialize(compiled, fns, t0, strict, discrete)
    except (InitializationError, SimulationError) as path_failure:
        try:
            init = Initializer(compiled, fns, t0, strict, discrete)
            return _run(init), init
        except (InitializationError, SimulationError) as failure:
            raise _homotopy_failed(failure, path_failure.message) from None


HOMOTOPY_FIRST_STEP = 0.1
HOMOTOPY_MIN_STEP = 1e-4


def homotopy_initialize(compiled, fns, t0, strict, discrete):
    """The initialization with homotopy(actual, simplified) = lambda*actual + (1 - lambda)*
    simplified: solved at lambda = 0 from the start values, then followed to lambda = 1, each
    solution the start of the next (a step that fails is halved, down to HOMOTOPY_MIN_STEP).
    The solution at lambda = 1 is the actual problem's. Raises InitializationError with the
    place where the path stops."""
    from compiler.runtime.support import HOMOTOPY_LAMBDA

    lam, step, x, steps = 0.0, HOMOTOPY_FIRST_STEP, None, 0
    try:
        HOMOTOPY_LAMBDA[0] = 0.0
        try:
            init = Initializer(compiled, fns, t0, strict, discrete)
            x = _run(init)
        except (InitializationError, SimulationError) as e:
            raise InitializationError(f"the simplified problem (lambda = 0) fails: "
                                      f"{e.message}") from None
        while lam < 1.0:
            trial = min(1.0, lam + step)
            HOMOTOPY_LAMBDA[0] = trial
            try:
                init = Initializer(compiled, fns, t0, strict, discrete)
                init.x_start = x
                x, lam, steps = _run(init), trial, steps + 1
                step *= 2.0 if step < 0.5 else 1.0
            except (InitializationError, SimulationError) as e:
                step *= 0.5
                if step < HOMOTOPY_MIN_STEP:
                    raise InitializationError(f"the homotopy path stops at lambda = "
                                              f"{lam:.6g}: {e.message}") from None
    finally:
        HOMOTOPY_LAMBDA[0] = 1.0
    init.notes.append(f"the initial conditions are solved along homotopy(), from the "
                      f"simplified problem to the actual one in {steps} steps")
    return x, init


def _run(init) -> np.ndarray:
    """The initial states; with homotopy() also every algebraic variable at them (its
    nonlinear systems are solved here, where a failure can still take the homotopy path)."""
    x = init.run()
    if getattr(init.c, "has_homotopy", False):
        init.fns["outputs"](init.t0, x)
    return x


def _homotopy_failed(failure, why: str):
    return InitializationError(f"{failure.message}; homotopy() did not help: {why}",
                               getattr(failure, "span", None))
