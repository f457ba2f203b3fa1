"""Consistent initial values: the states that satisfy the initial equations at the start time.

The unknowns are the states; every other variable is computed from them by the blocks. An
initial equation of the form ``x - <knowns> = 0`` fixes its state directly. The remaining
equations and states must match one to one (structurally, by the states each equation depends
on through the blocks); then a damped Newton iteration with a finite-difference Jacobian
solves them, starting from the start values. Mismatches and failures are InitializationErrors
that name the states or the equations.
"""
from __future__ import annotations

import math

import numpy as np

from pshev_dsl.diagnostics import InitializationError, Span

MAX_ITER = 50
STEP_TOL = 1e-11  # relative Newton step that counts as converged
SINGULAR = 1e-12  # ratio of extreme singular values below which the system is singular
MIN_VECTOR_COLUMNS = 8  # from this many free states the Jacobian is built with numpy at once
VECTOR_BUDGET = 2_000_000  # output values per vectorised evaluation (bounds the memory)


class Initializer:
    def __init__(self, compiled, fns, t0: float):
        self.c = compiled
        self.fns = fns
        self.t0 = t0
        self.iterations = 0
        self.residual_calls = 0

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

    # the problem -------------------------------------------------------------------------
    def run(self) -> np.ndarray:
        c = self.c
        x = np.array(self.fns["starts"](), dtype=float)
        fixed = self.apply_direct(x)
        direct_eqs = {e for e, _ in c.init_direct}
        rest = [k for k in range(len(c.init_texts)) if k not in direct_eqs]
        free = [i for i in range(c.n_states) if i not in fixed]
        self.check_structure(rest, free, fixed)
        if free:
            x = self.newton(x, rest, free)
        return x

    def apply_direct(self, x) -> dict:
        fixed: dict = {}
        values = self.fns["init_direct"](self.t0)
        for (k, i), value in zip(self.c.init_direct, values):
            if i in fixed:
                raise InitializationError(
                    f"the initial conditions are over-specified: both '{self.eq(fixed[i])}' "
                    f"and '{self.eq(k)}' fix the start value of {self.c.state_names[i]}",
                    self.span(k))
            fixed[i] = k
            x[i] = value
        return fixed

    def check_structure(self, rest, free, fixed) -> None:
        free_set = set(free)
        adj = {k: [i for i in self.c.init_dependencies[k] if i in free_set] for k in rest}
        match = _max_matching(rest, adj)
        undetermined = [i for i in free if i not in match.values()]
        extra = [k for k in rest if k not in match]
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
        self.blocks = _block_triangular(rest, adj, match)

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
        vectors at once where the generated code allows (init_residuals_many)."""
        h = np.array([1e-7 * max(abs(x[i]), self.c.state_nominals[i]) for i in free])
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


def initialize(compiled, fns, t0: float) -> tuple[np.ndarray, dict]:
    """Consistent initial states at t0 and statistics (iterations, residual calls)."""
    init = Initializer(compiled, fns, t0)
    x = init.run()
    return x, {"init_iterations": init.iterations, "init_residual_calls": init.residual_calls}
