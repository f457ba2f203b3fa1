"""The Python API: load a model, flatten, compile (cached) and simulate it.

    from pshev_dsl import api
    m = api.load("examples/first.pshev")            # a file (the only model in it), or
    m = api.load("Examples.First")                   # a class on the library path
    res = m.simulate(stop=1.0, interval=1e-3)        # -> Result: res.time, res["inertia1.w"]

Each stage is also reachable on its own: `m.flat()`, `m.dae()`, `m.causal()`, `m.compiled()`.
A compiled model is cached on disk; a cache hit loads it without importing sympy, lark or
networkx (the key covers the compiler version, the model name and every source file read).
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from pshev_dsl.diagnostics import NameLookupError, UsageError

__all__ = ["load", "Model", "find_candidates"]

VERSION = "pshev-0.1.0"


def load(target: str, model: str | None = None, path: list | None = None) -> "Model":
    """A model from a `.pshev` file (class chosen by `model` or the only one) or a class name."""
    return Model(target, model, path)


class Model:
    def __init__(self, target: str, model: str | None = None, path: list | None = None):
        self.target, self.model_arg, self.path = str(target), model, path
        self._library = None
        self._qualname = None
        self._stages: dict = {}

    # ------------------------------------------------------------------ resolution
    @property
    def library(self):
        if self._library is None:
            from pshev_dsl.library import Library
            self._library = Library(self.path)
        return self._library

    @property
    def qualname(self) -> str:
        if self._qualname is None:
            self._qualname = self._resolve()
        return self._qualname

    def _resolve(self) -> str:
        if self.target.endswith(".pshev") or os.path.isfile(self.target):
            if not os.path.isfile(self.target):
                raise UsageError(f"no such file: '{self.target}'")
            stored = self.library.add_file(self.target)
            return choose_class(stored, self.model_arg, self.target)
        name = self.model_arg or self.target
        if self.library.lookup(name) is None:
            raise NameLookupError(f"class '{name}' not found on the library path "
                                  "(models/ and PSHEV_PATH)")
        return name

    # ------------------------------------------------------------------ stages
    def flat(self):
        if "flat" not in self._stages:
            from compiler.flatten import flatten
            self._stages["flat"] = flatten(self.library, self.qualname)
        return self._stages["flat"]

    def dae(self):
        if "dae" not in self._stages:
            from compiler.dae import from_flat
            self._stages["dae"] = from_flat(self.flat())
        return self._stages["dae"]

    def causal(self):
        if "causal" not in self._stages:
            from compiler.structure import causalize
            self._stages["causal"] = causalize(self.dae())
        return self._stages["causal"]

    def compiled(self, use_cache: bool = True):
        """The compiled model, from the source-level cache when nothing changed."""
        if "compiled" in self._stages:
            return self._stages["compiled"]
        key = self._source_key() if use_cache else None
        roots = self.library.paths
        hit = _load_by_source(key, roots) if key else None
        if hit is None:
            from compiler.codegen import compile_causal
            hit = compile_causal(self.causal(), use_cache=use_cache)
            if key:
                _store_source_index(key, self.library.files_used(), roots, hit)
        self._stages["compiled"] = hit
        return hit

    def simulate(self, **options):
        """Simulate; options as `compiler.runtime.simulate` (start, stop, interval, tolerance,
        method, params, progress, event_points, strict_init)."""
        from compiler.runtime import simulate
        return simulate(self.compiled(), **options)

    def _source_key(self) -> str:
        from compiler.codegen.cache import toolchain_digest
        spec = {"v": VERSION, "toolchain": toolchain_digest(), "target": os.path.abspath(self.target)
                if os.path.isfile(self.target) else self.target,
                "model": self.model_arg, "path": os.environ.get("PSHEV_PATH", ""),
                "extra": [str(p) for p in (self.path or [])]}
        return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:32]


# ---------------------------------------------------------------------- choosing a class
def find_candidates(stored) -> list:
    """Qualified names of the non-partial models and blocks of a parsed file."""
    from pshev_dsl import ast
    prefix = f"{stored.within}." if stored.within else ""
    out = []

    def visit(cls, qual):
        if cls.kind in ("model", "block") and not cls.partial:
            out.append(qual)
        for el in cls.elements:
            if isinstance(el, ast.ClassDef):
                visit(el, f"{qual}.{el.name}")

    for cls in stored.classes:
        visit(cls, prefix + cls.name)
    return out


def choose_class(stored, model: str | None, file: str) -> str:
    cands = find_candidates(stored)
    if model:
        prefix = f"{stored.within}." if stored.within else ""
        for q in cands + [prefix + model]:
            if q == model or q == prefix + model or q.endswith("." + model):
                return q
        raise NameLookupError(f"'{file}' has no model named '{model}'; it has: "
                              f"{', '.join(cands) or 'none'}")
    if len(cands) == 1:
        return cands[0]
    if not cands:
        raise UsageError(f"'{file}' has no non-partial model or block to simulate")
    raise UsageError(f"'{file}' has several models; choose one with --model: "
                     f"{', '.join(cands)}")


# ---------------------------------------------------------------------- source-level cache
def _cache_dir() -> Path:
    return Path(os.environ.get("PSHEV_CACHE") or Path.home() / ".cache" / "pshev")


def _file_digest(path: str) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _folders_state(roots) -> list:
    """(folder, mtime) of every folder on the library path: adding, removing or renaming a
    file changes its folder's mtime, so a new file that shadows a class (a package on
    PSHEV_PATH, searched first) invalidates the cached result."""
    out = []
    for root in roots:
        for folder, subdirs, _ in os.walk(root):
            subdirs[:] = sorted(d for d in subdirs if d != "__pycache__")
            try:
                out.append([folder, os.stat(folder).st_mtime_ns])
            except OSError:
                pass
    return out


def _load_by_source(key: str, roots=()):
    index = _cache_dir() / "index" / f"{key}.json"
    try:
        entry = json.loads(index.read_text())
    except OSError:
        return None
    except ValueError:
        entry = None
    from compiler.codegen.cache import load_cached, note
    try:
        fresh = all(_file_digest(path) == digest for path, digest in entry["deps"])
        fresh = fresh and entry["folders"] == _folders_state(roots)
        compiled_key = entry["compiled"] if fresh else None
    except (TypeError, KeyError, ValueError):  # not the entry this module writes
        note(f"the cache index entry {index} is damaged; compiled the model again")
        return None
    return load_cached(compiled_key) if isinstance(compiled_key, str) else None


def _store_source_index(key: str, files, roots, compiled) -> None:
    index = _cache_dir() / "index"
    try:
        index.mkdir(mode=0o700, parents=True, exist_ok=True)
        deps = [(str(f), _file_digest(str(f))) for f in files]
        entry = {"deps": deps, "folders": _folders_state(roots), "compiled": compiled.key}
        tmp = index / f"{key}.json.tmp{os.getpid()}"
        tmp.write_text(json.dumps(entry))
        tmp.replace(index / f"{key}.json")
    except OSError:
        pass  # a cache that cannot be written only costs time
