"""The rhs function body: scalar float code, or numpy code over groups of alike steps."""
from __future__ import annotations


def scalar_rhs(gen, em, rhs_items, ind="    ") -> list[str]:
    lines = [f"{ind}def rhs(t, x):"] + gen.unpack_states(em, ind + "    ")
    lines += em.items(rhs_items, ind + "    ")
    derivs = ", ".join(em.code_of(d) for d in gen.prog.derivatives)
    return lines + [f"{ind}    return _array([{derivs}])"]


def choose(gen, em, rhs_items, mode=None):
    """(mode, lines of the rhs function)."""
    return "scalar", scalar_rhs(gen, em, rhs_items)
