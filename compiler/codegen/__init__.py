"""Code generation: CausalModel -> CompiledModel (generated Python source, cached on disk).

Public API (imports are lazy so that loading a cached model never imports sympy):
    compile_causal(causal, use_cache=True, mode=None) -> CompiledModel
    load_cached(key) -> CompiledModel | None
    CompiledModel (compiler.codegen.compiled)
"""
from __future__ import annotations


def compile_causal(causal, use_cache: bool = True, mode: str | None = None):
    """Compile a CausalModel (structure IR) to a CompiledModel, using the disk cache.

    `mode` forces 'scalar' or 'vector' rhs code (default: chosen by a cost model); a forced
    mode is part of the cache key.
    """
    from compiler.codegen import cache

    key = cache.causal_key(causal) + ("" if mode is None else f"-{mode}")
    if use_cache:
        hit = cache.load_cached(key)
        if hit is not None:
            return hit
    from compiler.codegen.generate import generate

    compiled = generate(causal, key, mode)
    if use_cache:
        cache.store(compiled)
    return compiled


def load_cached(key: str):
    from compiler.codegen.cache import load_cached as _load

    return _load(key)


def __getattr__(name):
    if name == "CompiledModel":
        from compiler.codegen.compiled import CompiledModel

        return CompiledModel
    raise AttributeError(name)
