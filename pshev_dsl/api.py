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
import math
import os
from pathlib import Path

from pshev_dsl.diagnostics import NameLookupError, UsageError

__all__ = ["load", "Model", "find_candidates", "sweep"]

VERSION = "pshev-0.1.0"


def load(target: str, model: str | None = None, path: list | None = None) -> "Model":
    """A model from a `.pshev` file (class chosen by `model` or the only one) or a class name."""
    return Model(target, model, path)


def sweep(target: str, model: str | None = None, path: list | None = None, **options):
    """A parameter sweep on Dask (pshev_dsl/sweeping.py: grid, samples, dists, seed, vars,
    start, stop, ..., workers, scheduler, keep, out) -> compiler.sweep.table.Table."""
    from pshev_dsl.sweeping import sweep as run_sweep
    return run_sweep(load(target, model, path), **options)


class Model:
    def __init__(self, target: str, model: str | None = None, path: list | None = None,
                 modifiers: dict | None = None, tables: dict | None = None):
        self.target, self.model_arg, self.path = str(target), model, path
        self.modifiers = dict(modifiers or {})  # structural parameter values: re-flattened
        self.tables = dict(tables or {})  # top-level input name -> (times, values)
        self._library = None
        self._qualname = None
        self._stages: dict = {}
        self._meta = None  # {"inputs": undriven top-level inputs, "structural": names}

    # ------------------------------------------------------------------ resolution
    @property
    def library(self):
        if self._library is None:
            from pshev_dsl.library import Library
            self._library = Library(self.path)
        return self._library

    @property
    def roots(self) -> list:
        """The library path's folders, without parsing anything (the cache checks them)."""
        if self._library is not None:
            return self._library.paths
        from pshev_dsl.libpath import default_paths
        return [Path(p) for p in (default_paths() if self.path is None else self.path)]

    @property
    def qualname(self) -> str:
        if self._qualname is None:
            self._qualname = self._resolve()
        return self._qualname

    def _resolve(self) -> str:
        if self.target.endswith((".pshev", ".mo")) or os.path.isfile(self.target):
            if not os.path.isfile(self.target):
                raise UsageError(f"no such file: '{self.target}'")
            stored = self.library.add_file(self.target)
            return choose_class(stored, self.model_arg, self.target)
        name = self.model_arg or self.target
        if self.library.lookup(name) is None:
            raise NameLookupError(f"class '{name}' not found on the library path "
                                  "(PSHEV_PATH, models/, MODELICAPATH)",
                                  notes=_near_names(self.library, name))
        return name

    # ------------------------------------------------------------------ stages
    def flat(self):
        if "flat" not in self._stages:
            from compiler.flatten import flatten
            from compiler.flatten.inputs import drive_inputs
            from compiler.runtime.progress import phase
            with phase("parse"):
                name = self.qualname
            lib = self.library
            before = lib.parse_seconds
            with phase("flatten", lambda: _parsed_during(lib, before)):
                flat = flatten(lib, name, modifiers=self.modifiers)
                self._stages["flat"] = drive_inputs(flat, self.tables)
        return self._stages["flat"]

    def dae(self):
        if "dae" not in self._stages:
            from compiler.dae import from_flat
            from compiler.runtime.progress import phase
            flat = self.flat()
            with phase("DAE (sympy)", lambda: f"{len(flat.equations)} equations"):
                self._stages["dae"] = from_flat(flat)
        return self._stages["dae"]

    def causal(self):
        if "causal" not in self._stages:
            from compiler.runtime.progress import phase
            from compiler.structure import causalize
            dae = self.dae()
            with phase("structure (matching, index reduction, BLT, tearing)"):
                self._stages["causal"] = causalize(dae)
        return self._stages["causal"]

    def compiled(self, use_cache: bool = True):
        """The compiled model, from the source-level cache when nothing changed."""
        if "compiled" in self._stages:
            return self._stages["compiled"]
        key = self._source_key() if use_cache else None
        roots = self.roots
        hit, self._meta = _load_by_source(key, roots) if key else (None, None)
        if hit is None:
            from compiler.codegen import compile_causal
            from compiler.runtime.progress import phase
            causal = self.causal()
            with phase("codegen"):
                hit = compile_causal(causal, use_cache=use_cache)
            self._meta = self._flat_meta()
            if key:
                _store_source_index(key, self.library.files_used(), roots, hit, self._meta)
        self._stages["compiled"] = hit
        return hit

    def meta(self) -> dict:
        """{"inputs": the undriven top-level inputs, "structural": the parameters the
        structure depends on (array sizes, conditions, Evaluate=true), "outputs": the
        top-level outputs, "descriptions": name -> 'text [unit]'}; cached with the model."""
        if self._meta is None:
            self.compiled()
        if self._meta is None:
            self._meta = self._flat_meta()
        return self._meta

    def _flat_meta(self) -> dict:
        flat = self.flat()
        return {"inputs": [v.name for v in flat.variables if v.top_input],
                "structural": [v.name for v in flat.variables if v.structural],
                **_declarations(flat)}

    def simulate(self, inputs=None, **options):
        """Simulate; options as `compiler.runtime.simulate` (start, stop, interval, tolerance,
        method, params, progress, event_points, strict_init, times). `inputs` drives top-level
        inputs: name -> (times, values) or a function of time (pshev_dsl/inputs.py). A
        parameter in `params` that the structure depends on is applied by flattening and
        compiling again for its value (cached like any model)."""
        from compiler.runtime import simulate
        model, options = self._variant(inputs, options)
        res = simulate(model.compiled(), **options)
        res.units, res.descriptions = model.units(), model.descriptions()
        undriven = model.meta()["inputs"]
        if undriven:
            res.stats.notes.append(_undriven_note(undriven))
        return res

    def _variant(self, inputs, options: dict):
        """The model to run for these inputs and structural parameter values, and the options
        left for the runtime."""
        params = dict(options.get("params") or {})
        structural = set(self.meta()["structural"]) if params else set()
        structural -= set(self.compiled().constant_names) if structural else set()
        starts = self._start_names(params)
        mods = {k: _structural_value(k, v) for k, v in params.items() if k in structural}
        mods.update({k: _start_value(k, params[k]) for k in starts})
        if not mods and not inputs:
            return self, options
        from pshev_dsl.inputs import tables
        rest = {k: v for k, v in params.items() if k not in mods}
        options = {**options, "params": rest or None}
        tabs = self.tables
        if inputs:
            start, stop = self._span_of_run(options)
            tabs = {**tabs, **tables(inputs, start, stop)}
        model = Model(self.target, self.model_arg, self.path, {**self.modifiers, **mods}, tabs)
        model._library, model._qualname = self._library, self._qualname
        return model, options

    def _start_names(self, params) -> set:
        """The `name.start` entries of params that set a variable's start value (a state's,
        or an iteration variable's guess): applied as the modifier `M(name(start = v))`, so
        the model is flattened and compiled again for them, as OpenModelica's -override and
        Dymola's start values do."""
        if not params:
            return set()
        compiled = self.compiled()
        variables = set(compiled.output_names) - set(compiled.parameter_names)
        return {k for k in params if k.endswith(".start") and k[:-len(".start")] in variables}

    def _span_of_run(self, options: dict):
        e_start, e_stop, _, _ = self.compiled().experiment
        start = options.get("start")
        stop = options.get("stop")
        if stop is None and options.get("times") is not None:  # runtime: the last instant
            stop = max(float(max(options["times"])), e_start if start is None else start)
        return (e_start if start is None else float(start),
                e_stop if stop is None else float(stop))

    def descriptions(self) -> dict:
        """{variable name: 'description [unit]'} from the declarations, for result files."""
        return self._declared()["descriptions"]

    def units(self) -> dict:
        """{variable name: unit} from the declarations' `unit` attributes (those with one)."""
        return self._declared()["units"]

    def interface(self) -> tuple:
        """(the top-level inputs, the top-level outputs): names, in declaration order."""
        d = self._declared()
        return tuple(d["inputs"]), tuple(d["outputs"])

    def linearize(self, at=None, steady=False, inputs=None, outputs=None, params=None,
                  method=None):
        """compiler.linearize.linearize at time `at` (or a steady state near it); inputs and
        outputs default to the top-level `input` and `output` variables."""
        from compiler.linearize import linearize
        top_in, top_out = self.interface()
        model, options = self._variant(None, {"params": params})  # structural: recompiled
        return linearize(model.compiled(), top_in if inputs is None else inputs,
                         top_out if outputs is None else outputs, at=at, steady=steady,
                         params=options.get("params"), method=method)

    def _declared(self) -> dict:
        """The meta of the model with its outputs and descriptions (an older cache entry may
        lack them: then from the flat model)."""
        meta = self.meta()
        if "descriptions" not in meta or "units" not in meta:
            meta.update(_declarations(self.flat()))
        return meta

    def __repr__(self) -> str:
        try:
            name = self.qualname
        except Exception:  # a repr never fails: the class cannot be resolved
            name = self.model_arg or "?"
        where = f" from {self.target}" if self.target != name else ""
        compiled = self._stages.get("compiled")
        size = (f", {compiled.n_states} states, {len(compiled.output_names)} variables, "
                f"{len(compiled.parameter_names)} parameters") if compiled else ""
        return f"<Model {name}{where}{size}>"

    def _repr_html_(self) -> str:
        """Two tables of the flat model: its parameters and constants (name, unit, value,
        text), then its other variables (name, kind, unit, start, text)."""
        from compiler.runtime.tables import html_table
        flat = self.flat().variables
        fixed = [v for v in flat if v.variability in ("parameter", "constant")]
        other = [v for v in flat if v.variability not in ("parameter", "constant")]
        prow = [(v.name, v.variability, v.unit, _start(v), v.description) for v in fixed]
        vrow = [(v.name, _kind(v), v.unit, _start(v), v.description) for v in other]
        head = (f"model {self.qualname}: {len(other)} variables, {len(fixed)} parameters and "
                "constants")
        params = html_table(f"{head}; parameters", ("parameter", "kind", "unit", "value",
                                                   "description"),
                            prow[:HTML_ROWS], len(prow) - min(len(prow), HTML_ROWS))
        return params + html_table("variables", ("variable", "kind", "unit", "start",
                                                 "description"),
                                   vrow[:HTML_ROWS], len(vrow) - min(len(vrow), HTML_ROWS))

    def _source_key(self) -> str:
        from compiler.codegen.cache import toolchain_digest
        spec = {"v": VERSION, "toolchain": toolchain_digest(), "target": os.path.abspath(self.target)
                if os.path.isfile(self.target) else self.target,
                "model": self.model_arg, "path": os.environ.get("PSHEV_PATH", ""),
                "modelicapath": os.environ.get("MODELICAPATH", ""),
                "extra": [str(p) for p in (self.path or [])]}
        if self.modifiers:
            spec["modifiers"] = sorted((k, repr(v)) for k, v in self.modifiers.items())
        if self.tables:
            from pshev_dsl.inputs import digest
            spec["inputs"] = digest(self.tables)
        return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:32]


HTML_ROWS = 200  # variables shown by Model._repr_html_


def _near_names(library, name: str) -> tuple:
    """A 'did you mean' note for a class name not on the library path."""
    try:
        near = library.candidates(name)[:5]
    except Exception:  # a courtesy for the message; never fail because of it
        return ()
    return (f"did you mean: {', '.join(near)}?",) if near else ()


def _parsed_during(library, before: float) -> str:
    """'library files parsed: 0.41 s of it' when flattening parsed some."""
    spent = library.parse_seconds - before
    return f"parsing library files {spent:.2f} s of it" if spent >= 0.005 else ""


def _declarations(flat) -> dict:
    """The top-level outputs, the descriptions ('text [unit]') and the units of the flat
    model."""
    top = [v for v in flat.variables if "." not in v.name.split("[")[0]]
    texts = {v.name: _described(v) for v in flat.variables}
    return {"descriptions": {n: t for n, t in texts.items() if t},
            "units": {v.name: v.unit for v in flat.variables if v.unit},
            "outputs": [v.name for v in top if v.causality == "output"]}


def _described(v) -> str:
    return f"{v.description} [{v.unit}]" if v.unit else v.description


def _kind(v) -> str:
    kind = v.variability if v.variability != "continuous" else ""
    kind = " ".join(k for k in (kind, v.causality, "flow" if v.flow else "") if k)
    return kind or "continuous"


def _start(v) -> str:
    value = v.binding if v.binding is not None else v.start
    if value is None or isinstance(value, str):
        return value or ""
    if isinstance(value, bool) or type(value).__name__ in ("BooleanTrue", "BooleanFalse"):
        return "true" if bool(value) else "false"
    try:  # a number (sympy's Float prints 15 digits): as a person writes it
        return f"{float(value):.12g}"
    except (TypeError, ValueError):
        return str(value)  # an expression of other parameters


# ---------------------------------------------------------------------- choosing a class
def find_candidates(stored) -> list:
    """Qualified names of the non-partial models and blocks of a parsed file."""
    return [q for q, cls in file_classes(stored)
            if cls.kind in ("model", "block") and not cls.partial]


def file_classes(stored):
    """(qualified name, class) of every class of a parsed file, nested ones included."""
    from pshev_dsl import ast
    prefix = f"{stored.within}." if stored.within else ""

    def visit(cls, qual):
        yield qual, cls
        for el in cls.elements:
            if isinstance(el, ast.ClassDef):
                yield from visit(el, f"{qual}.{el.name}")

    for cls in stored.classes:
        yield from visit(cls, prefix + cls.name)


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


def _undriven_note(names) -> str:
    shown = ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")
    return (f"top-level input{'s' * (len(names) > 1)} {shown} not driven: held at the start "
            "value (0 if none); drive them with --input FILE.csv or simulate(inputs=...)")


def _start_value(name: str, value) -> float:
    """A start value given as `NAME.start`: a finite number (a Boolean or an infinite start
    is refused here, not deep in the flattening)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise UsageError(f"the start value '{name}' needs a finite number, not {value!r}")
    return float(value)


def _structural_value(name: str, value):
    """A structural parameter's new value as the modifier flattening takes (bool or number)."""
    if isinstance(value, (bool, int, float)):
        return value
    raise UsageError(f"parameter '{name}' needs a number or a Boolean, not {value!r}")


def _load_by_source(key: str, roots=()):
    """(the compiled model, its meta) from the source-level cache, or (None, None)."""
    index = _cache_dir() / "index" / f"{key}.json"
    try:
        entry = json.loads(index.read_text())
    except OSError:
        return None, None
    except ValueError:
        entry = None
    from compiler.codegen.cache import load_cached, note
    try:
        fresh = all(_file_digest(path) == digest for path, digest in entry["deps"])
        fresh = fresh and entry["folders"] == _folders_state(roots)
        compiled_key = entry["compiled"] if fresh else None
    except (TypeError, KeyError, ValueError):  # not the entry this module writes
        note(f"the cache index entry {index} is damaged; compiled the model again")
        return None, None
    hit = load_cached(compiled_key) if isinstance(compiled_key, str) else None
    meta = entry.get("meta")
    return (hit, meta) if hit is not None and isinstance(meta, dict) else (None, None)


def _store_source_index(key: str, files, roots, compiled, meta=None) -> None:
    index = _cache_dir() / "index"
    try:
        index.mkdir(mode=0o700, parents=True, exist_ok=True)
        deps = [(str(f), _file_digest(str(f))) for f in files]
        entry = {"deps": deps, "folders": _folders_state(roots), "compiled": compiled.key,
                 "meta": meta}
        tmp = index / f"{key}.json.tmp{os.getpid()}"
        tmp.write_text(json.dumps(entry))
        tmp.replace(index / f"{key}.json")
    except OSError:
        pass  # a cache that cannot be written only costs time
