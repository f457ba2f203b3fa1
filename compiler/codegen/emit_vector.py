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

from compiler.codegen.lower import TIME_NAME, Step, defines, names_in, uses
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
class Unit:
    """One piece of the vector rhs, in evaluation order.

    kind 'group': members evaluated as one numpy expression (no member uses another);
    kind 'scan': members form a chain m_j = m_(j-1) + r_j: the head is evaluated as a scalar,
    the r_j as one numpy expression, then one in-place cumulative sum;
    kind 'scalar': one item (a step that does not group, or a system solve).
    """

    kind: str
    members: list = field(default_factory=list)  # (step, leaves) in slot order
    template: Template | None = None  # of the first member (scan: of its r_j)
    item: object = None
    slots: range = range(0)


class VectorPlan:
    def __init__(self, prog, rhs_items):
        self.prog = prog
        self.const = prog.constants
        self.items = rhs_items
        self.alias: dict = {}
        self.slot = {s: i for i, s in enumerate(prog.states)}
        self.const_slots: dict = {}
        self.units = self.schedule(self.classify())
        self.allocate()

    def resolve(self, name: str) -> str:
        while name in self.alias:
            name = self.alias[name]
        return name

    def hot(self, names) -> list:
        return [self.resolve(n) for n in names if n not in self.const and n != TIME_NAME]

    def classify(self) -> list:
        """(item, template | None) per item; trivial copies become aliases."""
        entries = []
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
            entries.append((item, template))
        return entries

    # scheduling --------------------------------------------------------------------------
    def schedule(self, entries) -> list:
        """List scheduling into units: steps of one template class are batched whenever they
        are ready together (all of a class at once if possible, else the largest ready part),
        chains m_j = m_(j-1) + r_j become scans, everything else is a scalar unit."""
        nodes = self.nodes(entries)
        producer = {}
        for i, (_, _, _, defs, _) in enumerate(nodes):
            for n in defs:
                producer[n] = i
        users = [[] for _ in nodes]
        waiting = []
        for i, (_, _, _, _, used) in enumerate(nodes):
            deps = {producer[r] for r in self.hot(used) if r in producer} - {i}
            waiting.append(len(deps))
            for j in deps:
                users[j].append(i)
        remaining: dict = {}
        for key, *_ in nodes:
            remaining[key] = remaining.get(key, 0) + 1
        ready: dict = {}
        for i, w in enumerate(waiting):
            if w == 0:
                ready.setdefault(nodes[i][0], []).append(i)
        units = []
        while ready:
            key = max(ready, key=lambda k: (len(ready[k]) == remaining[k], len(ready[k]),
                                            -ready[k][0]))
            batch = ready.pop(key)
            remaining[key] -= len(batch)
            units.extend(self.unit(nodes, batch))
            for i in batch:
                for j in users[i]:
                    waiting[j] -= 1
                    if waiting[j] == 0:
                        ready.setdefault(nodes[j][0], []).append(j)
        if sum(remaining.values()):
            raise AssertionError("cyclic dependencies in the rhs program")  # a lowering bug
        return units

    def nodes(self, entries) -> list:
        """(key, kind, payload, defined names, used names) per schedulable node."""
        classes: dict = {}
        for item, template in entries:
            if template is not None:
                classes.setdefault(template.sig, []).append((item, template))
        in_scan = {}
        for members in classes.values():
            for chain in self.chains(members):
                chain = self.extend(chain, entries, in_scan)
                for step, _ in chain[0]:
                    in_scan[step.target] = chain
        nodes, done = [], set()
        for item, template in entries:
            chain = in_scan.get(getattr(item, "target", None))
            if chain is not None:
                if id(chain) not in done:
                    done.add(id(chain))
                    steps = [s for s, _ in chain[0]]
                    used = set().union(*(names_in(s.expr) for s in steps))
                    nodes.append((("scan", id(chain)), "scan", chain,
                                  [s.target for s in steps], used))
            elif template is None:
                nodes.append((("scalar", id(item)), "scalar", item, defines(item), uses(item)))
            else:
                nodes.append((template.sig, "group", (item, template), [item.target],
                              names_in(item.expr)))
        return nodes

    def unit(self, nodes, batch) -> list:
        kind = nodes[batch[0]][1]
        if kind == "scalar":
            return [Unit("scalar", item=nodes[batch[0]][2])]
        if kind == "scan":
            chain, template = nodes[batch[0]][2]
            return [Unit("scan", members=list(chain), template=template)]
        members = [nodes[i][2] for i in batch]
        if len(members) < MIN_GROUP:
            return [Unit("scalar", item=step) for step, _ in members]
        return [Unit("group", members=[(s, t.leaves) for s, t in members],
                     template=members[0][1])]

    def extend(self, chain, entries, in_scan):
        """Start a chain one step earlier when its head is `p + r` with p computed by a plain
        step and r alike the chain's other terms (p then becomes the scalar head): the whole
        recurrence, base included, then sits in one contiguous run of slots."""
        steps, template = chain
        head = steps[0][0]
        by_target = {item.target: item for item, t in entries
                     if isinstance(item, Step) and item.guard is None}
        for a in head.expr.args:
            base = by_target.get(self.resolve(a.name)) if a.is_Symbol else None
            if base is None or base.target in in_scan or base is head:
                continue
            others = [b for b in head.expr.args if b is not a]
            rest = others[0] if len(others) == 1 else sympy.Add(*others, evaluate=False)
            try:
                tp = Template(rest, self.const)
            except Unsupported:
                continue
            if tp.sig == template.sig:
                return [(base, None), (head, tp.leaves)] + list(steps[1:]), template
        return chain

    def chains(self, members) -> list:
        """Chains m_j = m_(j-1) + r_j (r_j of one template) among the steps of a class.

        Returns [(chain, template of r)], chain = [(step, leaves of r_j)], the head first
        (its leaves None); only chains of at least MIN_GROUP steps.
        """
        targets = {step.target for step, _ in members}
        prev, rest = {}, {}
        for step, _ in members:
            e = step.expr
            if not e.is_Add:
                return []
            links = [a for a in e.args if a.is_Symbol and self.resolve(a.name) in targets]
            if len(links) == 1:
                prev[step.target] = self.resolve(links[0].name)
                others = [a for a in e.args if a is not links[0]]
                rest[step.target] = others[0] if len(others) == 1 else \
                    sympy.Add(*others, evaluate=False)
        successors: dict = {}
        for t, p in prev.items():
            successors.setdefault(p, []).append(t)
        nxt = {p: ts[0] for p, ts in successors.items() if len(ts) == 1}
        linked = set(nxt.values())
        steps = {step.target: step for step, _ in members}
        out = []
        for head in (t for t in steps if t not in linked and t in nxt):
            chain, templates, t = [(steps[head], None)], [], head
            while t in nxt:
                t = nxt[t]
                try:
                    templates.append(Template(rest[t], self.const))
                except Unsupported:
                    break
                chain.append((steps[t], templates[-1].leaves))
            if len(chain) >= MIN_GROUP and len({tp.sig for tp in templates}) == 1:
                out.append((chain, templates[0]))
        return out

    # slots -------------------------------------------------------------------------------
    def allocate(self) -> None:
        """Slots in evaluation order: contiguous per group (members sorted by leaf slots)."""
        consumed = {self.resolve(d) for d in self.prog.derivatives}
        for u in self.units:
            for _, leaves in u.members:
                consumed |= {self.resolve(n) for kind, n in (leaves or ()) if kind == "h"}
            if u.kind == "scan":
                consumed |= set(self.hot(names_in(u.members[0][0].expr)))
        self.in_v = consumed
        self.vector_targets = set()
        nxt = len(self.prog.states)
        for u in self.units:
            if u.kind == "scalar":
                for t in defines(u.item):
                    if t in consumed:
                        self.slot[t] = nxt
                        nxt += 1
                continue
            if u.kind == "group":
                u.members.sort(key=lambda m: tuple(self.slot.get(self.resolve(n), -1)
                                                   for kind, n in m[1] if kind == "h"))
            u.slots = range(nxt, nxt + len(u.members))
            for (step, _), s in zip(u.members, u.slots):
                self.slot[step.target] = s
                self.vector_targets.add(step.target)
            nxt += len(u.members)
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
        for u in self.units:
            if u.kind == "scalar":
                total += _item_cost(u.item, MIXED_OP) + MIXED_READ * len(uses(u.item))
                total += MIXED_STORE * sum(1 for t in defines(u.item) if t in self.in_v)
                continue
            members = u.members if u.kind == "group" else u.members[1:]
            size = len(members)
            total += _ops(u.template.expr) * (VEC_OP + VEC_ELEM * size) + VEC_STORE
            for j, (kind, _) in enumerate(u.template.leaves):
                if kind == "h":
                    slots = [self.slot[self.resolve(leaves[j][1])] for _, leaves in members]
                    total += VEC_SLICE if _progression(slots) else VEC_FANCY + VEC_ELEM * size
            if u.kind == "scan":
                total += VEC_OP + MIXED_OP * _ops(u.members[0][0].expr) + MIXED_STORE
        return total + VEC_FANCY + VEC_ELEM * len(self.prog.derivatives)

    # emission ----------------------------------------------------------------------------
    def emit(self, em, ind="    ") -> list[str]:
        setup = [f"{ind}_v = _zeros({self.size})"]
        for name, s in self.const_slots.items():
            setup.append(f"{ind}_v[{s}] = {em.code_of(name)}")
        body = [f"{ind}def rhs(t, x):", f"{ind}    _v[:{len(self.prog.states)}] = x"]
        names = _VectorNames(self, em)
        sub = type(em)(self.prog, em.syms, em.fresh)
        sub.names, sub.pr = names, Printer(names)
        counter = [0]
        inner = ind + "    "
        for u in self.units:
            if u.kind == "group":
                body.append(self.group_line(u, u.members, u.slots, em, setup, counter, inner))
            elif u.kind == "scan":
                head, a, b = u.members[0][0], u.slots.start, u.slots.stop
                body.append(f"{inner}_v[{a}] = {sub.pr(head.expr)}")
                body.append(self.group_line(u, u.members[1:], range(a + 1, b), em, setup,
                                            counter, inner))
                body.append(f"{inner}_cumsum(_v[{a}:{b}], out=_v[{a}:{b}])")
            else:
                body += sub.items([u.item], inner)
                for t in defines(u.item):
                    if t in self.in_v:
                        body.append(f"{inner}_v[{self.slot[t]}] = {names(t)}")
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

    def group_line(self, u: Unit, members, slots, em, setup, counter, ind) -> str:
        codes = {}
        for j, (kind, _) in enumerate(u.template.leaves):
            leaf = [leaves[j][1] for _, leaves in members]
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
                codes[f"L{j}"] = self.gather([self.slot[self.resolve(n)] for n in leaf], setup,
                                             counter, "    ")
        expr = Printer(codes, vector=True)(u.template.expr)
        return f"{ind}_v[{slots.start}:{slots.stop}] = {expr}"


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
        elif r in plan.slot and (r in plan.prog.states or r in plan.vector_targets):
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
