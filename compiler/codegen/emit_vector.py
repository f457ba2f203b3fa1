"""The rhs function body: scalar float code, or numpy code over groups of alike steps.

Large models are mostly many copies of a few components (a chain of 400 inertias is 400 times
the same three equations). Scalar code then pays ~25 ns per operation and per value; numpy
pays ~0.5 us per operation *on a whole array*. The vector mode finds the steps that share one
expression template (same tree, same kinds of leaves) at the same dependency depth, gives each
group a contiguous run of slots in one work array `_v`, and evaluates the group as one numpy
expression over gathered leaves (slices where the slots form a progression, index arrays
otherwise, bind-time arrays for parameter leaves). Steps that do not group, and algebraic
systems, run as scalar code reading and writing `_v`. A cost model (calibrated on CPython 3.11
with numpy 2) picks the cheaper mode per model.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import sympy

from compiler.codegen.lower import TIME_NAME, LinearSolve, NewtonSolve, Step, defines, uses
from compiler.codegen.printer import _NUMPY_FUNCS, CodegenError, Printer, Unsupported

MIN_GROUP = 4  # fewer alike steps than this stay scalar

# Cost model, nanoseconds.
SCALAR_OP, SCALAR_VALUE, SCALAR_BASE = 25, 15, 1000
VEC_OP, VEC_ELEM, VEC_SLICE, VEC_FANCY, VEC_STORE, VEC_BASE = 600, 1.5, 200, 700, 300, 2000
MIXED_OP, MIXED_READ, MIXED_STORE = 80, 50, 60
SYSTEM_COST = 5000


def scalar_rhs(gen, em, rhs_items, ind="    ") -> list[str]:
    lines = [f"{ind}def rhs(t, x):"] + gen.unpack_states(em, ind + "    ")
    lines += em.items(rhs_items, ind + "    ")
    derivs = ", ".join(em.code_of(d) for d in gen.prog.derivatives)
    return lines + [f"{ind}    return _array([{derivs}])"]


def choose(gen, em, rhs_items, mode=None):
    """(mode, lines of the rhs function): 'scalar', 'vector', or None = the cheaper one."""
    if mode not in (None, "scalar", "vector"):
        raise ValueError(f"unknown code generation mode {mode!r}")
    if mode == "scalar":
        return "scalar", scalar_rhs(gen, em, rhs_items)
    plan = VectorPlan(gen.prog, rhs_items)
    if mode is None and plan.cost() >= scalar_cost(gen.prog, rhs_items):
        return "scalar", scalar_rhs(gen, em, rhs_items)
    return "vector", plan.emit(em)


# templates ---------------------------------------------------------------------------------
def _ops(e) -> int:
    if isinstance(e, (int, float)) or e.is_Atom:
        return 0
    own = len(e.args) - 1 if (e.is_Add or e.is_Mul) else 1
    return own + sum(_ops(a) for a in e.args)


class Template:
    """Signature, placeholder expression and leaves of one step's expression."""

    def __init__(self, expr, const: set):
        self.const = const
        self.memo: dict = {}
        self.sig = self._sig(expr)
        self.leaves: list = []  # (kind, name) in placeholder order
        self.expr = self._build(expr)

    def kind(self, name: str) -> str:
        return "t" if name == TIME_NAME else ("k" if name in self.const else "h")

    def _sig(self, e) -> str:
        if e.is_Symbol:
            return self.kind(e.name)
        if e.is_Number:
            return "#" + str(e)  # sorts before symbols and functions
        name = type(e).__name__
        if not (e.is_Add or e.is_Mul or e.is_Pow or name in _NUMPY_FUNCS):
            raise Unsupported(name)
        if name in ("Min", "Max") and len(e.args) != 2:
            raise Unsupported(name)
        sigs = [self._sig(a) for a in e.args]
        order = list(range(len(e.args)))
        if e.is_Add or e.is_Mul:
            order.sort(key=lambda i: sigs[i])
        self.memo[id(e)] = order
        return f"{name}({','.join(sigs[i] for i in order)})"

    def _build(self, e):
        if e.is_Symbol:
            self.leaves.append((self.kind(e.name), e.name))
            return sympy.Symbol(f"L{len(self.leaves) - 1}")
        if e.is_Number:
            return e
        args = [self._build(e.args[i]) for i in self.memo[id(e)]]
        return e.func(*args, evaluate=False) if (e.is_Add or e.is_Mul) else e.func(*args)


@dataclass
class Group:
    depth: int
    template: Template  # of the first member
    members: list = field(default_factory=list)  # (target, leaves)
    slots: range = range(0)


@dataclass
class Scalar:
    depth: int
    item: object


class VectorPlan:
    def __init__(self, prog, rhs_items):
        self.prog = prog
        self.const = prog.constants
        self.items = rhs_items
        self.alias: dict = {}
        self.depth = {s: 0 for s in prog.states}
        self.groups: list[Group] = []
        self.scalars: list[Scalar] = []
        self.slot = {s: i for i, s in enumerate(prog.states)}
        self.const_slots: dict = {}
        self.classify()
        self.allocate()

    def resolve(self, name: str) -> str:
        while name in self.alias:
            name = self.alias[name]
        return name

    def depth_of(self, names) -> int:
        hot = [self.resolve(n) for n in names if n not in self.const and n != TIME_NAME]
        return 1 + max((self.depth.get(n, 0) for n in hot), default=0)

    def classify(self) -> None:
        by_key: dict = {}
        for item in self.items:
            if isinstance(item, Step) and item.guard is None and isinstance(item.expr, sympy.Symbol) \
                    and item.expr.name not in self.const and item.expr.name != TIME_NAME:
                self.alias[item.target] = item.expr.name
                continue
            template = None
            if isinstance(item, Step) and item.guard is None:
                try:
                    template = Template(item.expr, self.const)
                except Unsupported:
                    template = None
            if template is None:
                d = self.depth_of(uses(item))
                for t in defines(item):
                    self.depth[t] = d
                self.scalars.append(Scalar(d, item))
                continue
            d = self.depth_of([n for _, n in template.leaves])
            self.depth[item.target] = d
            group = by_key.get((d, template.sig))
            if group is None:
                group = by_key[(d, template.sig)] = Group(d, template)
                self.groups.append(group)
            group.members.append((item, template.leaves))
        small = [g for g in self.groups if len(g.members) < MIN_GROUP]
        self.groups = [g for g in self.groups if len(g.members) >= MIN_GROUP]
        for g in small:
            self.scalars.extend(Scalar(g.depth, step) for step, _ in g.members)
        self.scalars.sort(key=lambda s: s.depth)  # stable: keeps program order per depth
        self.group_targets = {step.target for g in self.groups for step, _ in g.members}

    def allocate(self) -> None:
        """Contiguous slots per group (members sorted by their leaves' slots)."""
        consumed = {self.resolve(n) for g in self.groups for _, leaves in g.members
                    for kind, n in leaves if kind == "h"}
        consumed |= {self.resolve(d) for d in self.prog.derivatives}
        self.in_v = consumed
        nxt = len(self.prog.states)
        for depth in sorted({g.depth for g in self.groups} | {s.depth for s in self.scalars}):
            for g in self.groups:
                if g.depth != depth:
                    continue
                g.members.sort(key=lambda m: tuple(self.slot.get(self.resolve(n), -1)
                                                   for kind, n in m[1] if kind == "h"))
                g.slots = range(nxt, nxt + len(g.members))
                for (step, _), s in zip(g.members, g.slots):
                    self.slot[step.target] = s
                nxt += len(g.members)
            for sc in self.scalars:
                if sc.depth != depth:
                    continue
                for t in defines(sc.item):
                    if t in consumed:
                        self.slot[t] = nxt
                        nxt += 1
        for d in self.prog.derivatives:
            r = self.resolve(d)
            if r not in self.slot:  # a derivative that is a known: filled at bind time
                self.const_slots[r] = nxt
                self.slot[r] = nxt
                nxt += 1
        self.size = nxt

    # cost --------------------------------------------------------------------------------
    def cost(self) -> float:
        n = len(self.prog.states)
        total = VEC_BASE + VEC_STORE + VEC_ELEM * n
        for g in self.groups:
            size = len(g.members)
            total += _ops(g.template.expr) * (VEC_OP + VEC_ELEM * size) + VEC_STORE
            for j, (kind, _) in enumerate(g.template.leaves):
                if kind == "h":
                    slots = [self.slot[self.resolve(leaves[j][1])] for _, leaves in g.members]
                    total += VEC_SLICE if _progression(slots) else VEC_FANCY + VEC_ELEM * size
        for sc in self.scalars:
            total += _item_cost(sc.item, MIXED_OP) + MIXED_READ * len(uses(sc.item))
            total += MIXED_STORE * sum(1 for t in defines(sc.item) if t in self.in_v)
        return total + VEC_FANCY + VEC_ELEM * len(self.prog.derivatives)

    # emission ----------------------------------------------------------------------------
    def emit(self, em, ind="    ") -> list[str]:
        setup = [f"{ind}_v = _zeros({self.size})"]
        for name, s in self.const_slots.items():
            setup.append(f"{ind}_v[{s}] = {em.code_of(name)}")
        body = [f"{ind}def rhs(t, x):", f"{ind}    _v[:{len(self.prog.states)}] = x"]
        names = _VectorNames(self, em)
        sub = type(em)(self.prog, em.real, em.fresh)
        sub.names, sub.pr = names, Printer(names)
        depths = sorted({g.depth for g in self.groups} | {s.depth for s in self.scalars})
        counter = [0]
        for depth in depths:
            for g in self.groups:
                if g.depth == depth:
                    body.append(self.group_line(g, em, setup, counter, ind + "    "))
            for sc in self.scalars:
                if sc.depth == depth:
                    body += sub.items([sc.item], ind + "    ")
                    for t in defines(sc.item):
                        if t in self.in_v:
                            body.append(f"{ind}    _v[{self.slot[t]}] = {names(t)}")
        out = [self.slot[self.resolve(d)] for d in self.prog.derivatives]
        body.append(f"{ind}    return {self.gather(out, setup, counter, ind, copy=True)}")
        return setup + body

    def gather(self, slots, setup, counter, ind, copy=False) -> str:
        if len(set(slots)) == 1 and not copy:
            return f"_v[{slots[0]}]"
        step = _progression(slots)
        if step:
            a, b = slots[0], slots[-1] + step
            stop = "" if b < 0 else str(b)
            text = f"_v[{a}:{stop}]" if step == 1 else f"_v[{a}:{stop}:{step}]"
            return text + (".copy()" if copy else "")
        counter[0] += 1
        name = f"_I{counter[0]}"
        setup.append(f"{ind}{name} = _array({list(slots)!r}, dtype=np.intp)")
        return f"_v[{name}]"

    def group_line(self, g: Group, em, setup, counter, ind) -> str:
        codes = {}
        for j, (kind, _) in enumerate(g.template.leaves):
            leaf = [leaves[j][1] for _, leaves in g.members]
            if kind == "t":
                codes[f"L{j}"] = "t"
            elif kind == "k":
                if len(set(leaf)) == 1:
                    codes[f"L{j}"] = em.code_of(leaf[0])
                else:
                    counter[0] += 1
                    name = f"_K{counter[0]}"
                    setup.append(f"    {name} = _array([{', '.join(em.code_of(n) for n in leaf)}])")
                    codes[f"L{j}"] = name
            else:
                slots = [self.slot[self.resolve(n)] for n in leaf]
                codes[f"L{j}"] = self.gather(slots, setup, counter, "    ")
        expr = Printer(codes, vector=True)(g.template.expr)
        return f"{ind}_v[{g.slots.start}:{g.slots.stop}] = {expr}"


class _VectorNames:
    """Code names for scalar items in vector mode: `_v[slot]` for values in the work array."""

    def __init__(self, plan: VectorPlan, em):
        self.plan = plan
        self.em = em
        self.map: dict = {"time": "t"}
        self.count = 0

    def __call__(self, name: str) -> str:
        code = self.map.get(name)
        if code is not None:
            return code
        plan = self.plan
        r = plan.resolve(name)
        if r in plan.const:
            code = self.em.code_of(r)
        elif r in plan.slot and (r in plan.prog.states or r in plan.group_targets):
            code = f"_v[{plan.slot[r]}]"
        elif r != name:
            code = self(r)
        elif name.startswith("@"):
            code = "_" + name[1:]
        else:
            code = f"s{self.count}"
            self.count += 1
        self.map[name] = code
        return code


def _progression(slots) -> int:
    """The common step if the slots form an arithmetic progression (non-zero), else 0."""
    if len(slots) < 2:
        return 1 if slots else 0
    step = slots[1] - slots[0]
    if step == 0:
        return 0
    for a, b in zip(slots, slots[1:]):
        if b - a != step:
            return 0
    return step


def _item_cost(item, per_op) -> float:
    if isinstance(item, Step):
        return per_op * _ops(item.expr)
    return SYSTEM_COST


def scalar_cost(prog, rhs_items) -> float:
    total = SCALAR_BASE + SCALAR_VALUE * (len(prog.states) + len(prog.derivatives))
    for item in rhs_items:
        total += _item_cost(item, SCALAR_OP) + SCALAR_VALUE * len(defines(item))
    return total
