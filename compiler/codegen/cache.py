"""The on-disk cache of CompiledModels, keyed by a content hash of the CausalModel.

Directory: $PSHEV_CACHE, else ~/.cache/pshev. One pickle per key (`<key>.pkl`), written
atomically. The key is the sha256 of a canonical text of the CausalModel (blocks, aliases,
initial equations, starts, the variable table, parameter bindings, experiment) plus the
code-generator version and the sympy version. Loading imports only
compiler.codegen.compiled (no sympy, lark or networkx).
"""
from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def source_digest(*folders: Path) -> str:
    """A short hash of the Python sources (and grammar) under `folders`, from their names,
    sizes and modification times: a cached result made by other compiler code than the
    running one is never reused (an edit changes the time stamp; reading the files would cost
    more than the cache hit it guards)."""
    h = hashlib.sha256()
    for folder in folders:
        for f in sorted(folder.rglob("*")):
            if f.suffix in (".py", ".lark") and "__pycache__" not in f.parts:
                st = f.stat()
                h.update(f"{f.relative_to(folder.parent).as_posix()}:{st.st_size}:"
                         f"{st.st_mtime_ns};".encode())
    return h.hexdigest()[:16]


# The generated code depends on the code generator itself: its source is part of the version.
VERSION = "codegen-6+" + source_digest(_PACKAGE)


def toolchain_digest() -> str:
    """The hash of the whole front end and compiler (for caches keyed by source files)."""
    root = _PACKAGE.parent.parent
    return source_digest(root / "compiler", root / "pshev_dsl")


def cache_dir() -> Path:
    root = os.environ.get("PSHEV_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "pshev"


def _path(key: str) -> Path:
    return cache_dir() / f"{key}.pkl"


def load_cached(key: str):
    """The CompiledModel stored under `key`, or None (missing, unreadable or stale)."""
    try:
        with open(_path(key), "rb") as f:
            compiled = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
        return None
    if getattr(compiled, "version", None) != VERSION:
        return None
    return compiled


def store(compiled, key: str | None = None) -> Path | None:
    """Write `compiled` under `key` (default: its own key); None if the cache is unwritable."""
    path = _path(key or compiled.key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            pickle.dump(compiled, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
    except OSError:
        return None
    return path


# canonical text ----------------------------------------------------------------------------
def _canon(e, out: list) -> None:
    """Append a canonical rendering of a sympy expression (or plain value) to `out`."""
    if e is None or isinstance(e, (bool, int, float, str)):
        out.append(repr(e))
        return
    if isinstance(e, (tuple, list)):
        out.append("[")
        for a in e:
            _canon(a, out)
            out.append(",")
        out.append("]")
        return
    if getattr(e, "is_Symbol", False):
        out.append("$" + e.name)
        return
    if getattr(e, "is_Number", False):
        out.append(repr(e))
        return
    args = getattr(e, "args", None)
    if args is None:
        out.append(repr(e))
        return
    out.append(type(e).__name__)
    out.append("(")
    for a in args:
        _canon(a, out)
        out.append(",")
    out.append(")")


def canonical_text(causal) -> str:
    out: list = [VERSION, _sympy_version(), causal.name, "|states"]
    for s in causal.states:
        _canon(s, out)
    out.append("|derivatives")
    for s in causal.derivatives:
        _canon(s, out)
    for b in causal.blocks:
        out.append("|" + type(b).__name__)
        for name in ("target", "expr", "unknowns", "matrix", "rhs", "residuals", "start"):
            if hasattr(b, name):
                out.append(name)
                _canon(getattr(b, name), out)
        for a in getattr(b, "inner", ()):
            out.append("inner")
            _canon(a.target, out)
            _canon(a.expr, out)
        out.append(repr(getattr(b, "name", "")))
        out.extend(repr(getattr(e, "text", "")) for e in getattr(b, "equations", ()) or ())
    out.append("|aliases")
    for s, e in causal.aliases:
        _canon(s, out)
        _canon(e, out)
    out.append("|initial")
    for e in causal.initial_equations:
        _canon(e.residual, out)
        out.append(repr(getattr(e, "text", "")))
        out.append(repr(getattr(e, "span", None)))  # messages quote the file it came from
    out.append("|starts")
    _canon(causal.state_starts, out)
    out.append(repr(tuple(getattr(causal, "state_init", ()))))
    out.append(repr(tuple(getattr(causal, "start_selects", ()))))
    for e in getattr(causal, "start_equations", ()):
        _canon(e.residual, out)
        out.append(repr(getattr(e, "text", "")))
    dae = causal.dae
    out.append("|vars")
    for v in dae.variables:
        out.append(repr((v.name, v.kind, v.type, v.fixed, v.nominal)))
        _canon(v.start, out)
        _canon(v.binding, out)
    out.append("|parameter_order")
    out.extend(s.name for s in dae.parameter_order)
    out.append("|events")
    for r in dae.relations:
        _canon(r.symbol, out)
        _canon(r.expr, out)
    for smp in dae.samples:
        out.append(repr((smp.symbol.name, str(smp.start), str(smp.interval))))
    for w in dae.when_clauses:
        out.append(repr((w.branches, w.algorithm)))
    for d in dae.discrete_equations:
        out.append(repr(d[:2]))
    out.append(repr(dae.experiment))
    return "\x1f".join(out)


def causal_key(causal) -> str:
    return hashlib.sha256(canonical_text(causal).encode("utf-8")).hexdigest()


def _sympy_version() -> str:
    import sympy

    return sympy.__version__
