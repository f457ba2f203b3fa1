"""The runtime: parameters, consistent initialization, integration, results.

Public API (imported lazily; none of it imports sympy, lark or networkx):
    simulate(compiled, start=None, stop=None, interval=None, tolerance=None, method=None,
             params=None, progress=None) -> Result          (compiler.runtime.simulation)
    Result, Stats                                            (compiler.runtime.result)
    resolve_parameters(compiled, params=None) -> list[float] (compiler.runtime.parameters)
    initialize(compiled, fns, t0) -> (x0, stats)             (compiler.runtime.initialization)
"""
from __future__ import annotations

_EXPORTS = {
    "simulate": "compiler.runtime.simulation",
    "Result": "compiler.runtime.result",
    "Stats": "compiler.runtime.result",
    "resolve_parameters": "compiler.runtime.parameters",
    "initialize": "compiler.runtime.initialization",
}


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(name)
    import importlib

    return getattr(importlib.import_module(module), name)
