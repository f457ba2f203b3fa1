"""Hand-built flat DAEs for the structure tests, shaped as the flattener produces them.

Components follow the MSL-named library in models/Rotational (Inertia, Spring, Damper with
relative states, IdealGear, Torque, Fixed); `connect` gives potential equalities and flow sums,
and `close` sets every unconnected flow to zero. The few tests here check the builders only.
"""
from __future__ import annotations

import sympy

from compiler.dae import DAE, DaeEquation, DaeVar, der_symbol
from pshev_dsl.diagnostics import Span

FILE = "model.pshev"


def der(sym):
    return der_symbol(sym)


class Flat:
    """A flat model under construction: variables, equations (with spans) and connections."""

    def __init__(self, name: str):
        self.name = name
        self.variables: list[DaeVar] = []
        self.equations: list[DaeEquation] = []
        self.initial: list[DaeEquation] = []
        self.flows: dict = {}  # flow symbol -> number of connections
        self.line = 1

    def span(self) -> Span:
        self.line += 1
        return Span(FILE, self.line, 3)

    def var(self, name, kind="continuous", **attributes) -> sympy.Symbol:
        sym = sympy.Symbol(name)
        self.variables.append(DaeVar(name, sym, kind, span=self.span(), **attributes))
        return sym

    def param(self, name, value) -> sympy.Symbol:
        return self.var(name, "parameter", binding=value, fixed=True)

    def eq(self, lhs, rhs, origin="", text=None) -> DaeEquation:
        lhs, rhs = sympy.sympify(lhs), sympy.sympify(rhs)
        e = DaeEquation(lhs - rhs, text or f"{lhs} = {rhs}", self.span(), origin)
        self.equations.append(e)
        return e

    def flange(self, prefix):
        phi, tau = self.var(f"{prefix}.phi"), self.var(f"{prefix}.tau")
        self.flows[tau] = 0
        return phi, tau

    def connect(self, *flanges):
        """One connect set of flanges (phi, tau): potentials equal, flows sum to zero."""
        first = flanges[0]
        for other in flanges[1:]:
            self.eq(first[0], other[0], text=f"{first[0].name} = {other[0].name} (connect)")
        total = sympy.Add(*[f[1] for f in flanges])
        self.eq(total, 0, text=f"{' + '.join(f[1].name for f in flanges)} = 0 (connect)")
        for f in flanges:
            self.flows[f[1]] += 1

    def close(self):
        """Unconnected flows are zero (as the flattener adds them)."""
        for tau, uses in self.flows.items():
            if uses == 0:
                self.eq(tau, 0, text=f"{tau.name} = 0 (unconnected flow)")
        self.flows = {t: 1 for t in self.flows}

    def dae(self) -> DAE:
        self.close()
        present = set().union(*(e.residual.free_symbols for e in self.equations))
        derivatives = {v.symbol: der(v.symbol) for v in self.variables
                       if der(v.symbol) in present}
        params = tuple(v.symbol for v in self.variables if v.kind in ("parameter", "constant"))
        return DAE(self.name, tuple(self.variables), tuple(self.equations), tuple(self.initial),
                   derivatives, params)


def inertia(m: Flat, name, J=1.0, phi=None, w=None, state_select="default"):
    """Rotational.Components.Inertia; phi/w: (start, fixed) or None. Returns its flanges."""
    Jp = m.param(f"{name}.J", J)
    fa, fb = m.flange(f"{name}.flange_a"), m.flange(f"{name}.flange_b")
    start = {"phi": phi, "w": w}
    attrs = {k: ({"start": v[0], "fixed": v[1]} if v else {}) for k, v in start.items()}
    p = m.var(f"{name}.phi", state_select=state_select, **attrs["phi"])
    wv = m.var(f"{name}.w", state_select=state_select, **attrs["w"])
    a = m.var(f"{name}.a")
    o = name
    m.eq(p, fa[0], o)
    m.eq(p, fb[0], o)
    m.eq(wv, der(p), o)
    m.eq(a, der(wv), o)
    m.eq(Jp * a, fa[1] + fb[1], o)
    return fa, fb


def spring(m: Flat, name, c=1.0, phi_rel0=0.0):
    cp, p0 = m.param(f"{name}.c", c), m.param(f"{name}.phi_rel0", phi_rel0)
    fa, fb = m.flange(f"{name}.flange_a"), m.flange(f"{name}.flange_b")
    phi_rel, tau = m.var(f"{name}.phi_rel", start=0), m.var(f"{name}.tau")
    m.eq(phi_rel, fb[0] - fa[0], name)
    m.eq(fb[1], tau, name)
    m.eq(fa[1], -tau, name)
    m.eq(tau, cp * (phi_rel - p0), name)
    return fa, fb


def damper(m: Flat, name, d=1.0, state_select="prefer"):
    """Rotational.Components.Damper with relative states (stateSelect prefer, as in MSL)."""
    dp = m.param(f"{name}.d", d)
    fa, fb = m.flange(f"{name}.flange_a"), m.flange(f"{name}.flange_b")
    phi_rel = m.var(f"{name}.phi_rel", start=0, state_select=state_select)
    w_rel = m.var(f"{name}.w_rel", start=0, state_select=state_select)
    a_rel, tau = m.var(f"{name}.a_rel", start=0), m.var(f"{name}.tau")
    m.eq(phi_rel, fb[0] - fa[0], name)
    m.eq(w_rel, der(phi_rel), name)
    m.eq(a_rel, der(w_rel), name)
    m.eq(fb[1], tau, name)
    m.eq(fa[1], -tau, name)
    m.eq(tau, dp * w_rel, name)
    return fa, fb


def ideal_gear(m: Flat, name, ratio=2.0):
    """Rotational.Components.IdealGear without support (phi_support = 0)."""
    r = m.param(f"{name}.ratio", ratio)
    fa, fb = m.flange(f"{name}.flange_a"), m.flange(f"{name}.flange_b")
    support = m.var(f"{name}.phi_support")
    phi_a, phi_b = m.var(f"{name}.phi_a"), m.var(f"{name}.phi_b")
    m.eq(support, 0, name)
    m.eq(phi_a, fa[0] - support, name)
    m.eq(phi_b, fb[0] - support, name)
    m.eq(phi_a, r * phi_b, name)
    m.eq(0, r * fa[1] + fb[1], name)
    return fa, fb


def torque(m: Flat, name, signal):
    """Rotational.Sources.Torque driven by `signal` (an expression of time and parameters)."""
    f = m.flange(f"{name}.flange")
    support = m.var(f"{name}.phi_support")
    tau = m.var(f"{name}.tau")
    m.eq(support, 0, name)
    m.eq(tau, signal, name)
    m.eq(f[1], -tau, name)
    return f


def fixed(m: Flat, name, phi0=0.0):
    p0 = m.param(f"{name}.phi0", phi0)
    f = m.flange(f"{name}.flange")
    m.eq(f[0], p0, name)
    return f


def chain(n: int, c=1.0e3, J=1.0) -> DAE:
    """A torque on the first of n inertias coupled by n-1 springs."""
    m = Flat(f"Chain{n}")
    t = sympy.Symbol("time")
    drive = torque(m, "torque", sympy.sin(t))
    prev = None
    for i in range(1, n + 1):
        fa, fb = inertia(m, f"inertia[{i}]", J, phi=(0.0, True), w=(0.0, True))
        m.connect(prev if prev else drive, fa)
        if i < n:
            sa, sb = spring(m, f"spring[{i}]", c)
            m.connect(fb, sa)
            prev = sb
    return m.dae()


def test_chain_builder_is_balanced():
    dae = chain(3)
    assert len(dae.equations) == len(dae.of_kind("continuous"))



def var(name, kind="continuous", **attributes) -> DaeVar:
    return DaeVar(name, sympy.Symbol(name), kind, **attributes)


def hand_dae(name, variables, equations, initial=()) -> DAE:
    """A DAE from DaeVars and (lhs, rhs) pairs; equation k gets line k + 2 of FILE."""
    eqs = []
    for k, (lhs, rhs) in enumerate(equations):
        lhs, rhs = sympy.sympify(lhs), sympy.sympify(rhs)
        eqs.append(DaeEquation(lhs - rhs, f"{lhs} = {rhs}", Span(FILE, k + 2, 3)))
    inits = [DaeEquation(sympy.sympify(lhs) - rhs, f"{lhs} = {rhs}") for lhs, rhs in initial]
    present = set().union(*(e.residual.free_symbols for e in eqs + inits))
    derivatives = {v.symbol: der(v.symbol) for v in variables if der(v.symbol) in present}
    params = tuple(v.symbol for v in variables if v.kind in ("parameter", "constant"))
    return DAE(name, tuple(variables), tuple(eqs), tuple(inits), derivatives, params)
