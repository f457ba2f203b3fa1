"""The on-disk cache of CompiledModels, keyed by a content hash of the CausalModel.

Directory: $PSHEV_CACHE, else ~/.cache/pshev (created private, mode 0700). One pickle per
key (`<key>.pkl`), written atomically. The key is the sha256 of a canonical text of the
whole CausalModel and its DAE (every field, walked generically: blocks, aliases, initial
equations, starts, the variable table, relations, when-clauses, assertions, experiment, ...)
plus the code-generator version and the sympy version. Loading imports only
compiler.codegen.compiled (no sympy, lark or networkx).

A pickle executes code when loaded, so an entry is loaded only when it and its folders (up to
the cache directory) belong to the user and are not writable by group or others
(`untrusted`); an entry that fails that test or cannot be read is compiled again, with a
note (`NOTES`, which the runtime passes on to the run's statistics).
"""
from __future__ import annotations

import dataclasses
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
        base = os.path.dirname(os.fspath(folder))
        for line in sorted(_source_stats(os.fspath(folder), base)):
            h.update(line.encode())
    return h.hexdigest()[:16]


def _source_stats(folder: str, base: str):
    """'relative/path.py:size:mtime_ns;' of each .py and .lark file under `folder` (os.scandir:
    a warm run pays this on every start)."""
    stack = [folder]
    while stack:
        with os.scandir(stack.pop()) as entries:
            for e in entries:
                if e.is_dir(follow_symlinks=False):
                    if e.name != "__pycache__":
                        stack.append(e.path)
                elif e.name.endswith((".py", ".lark")):
                    st = e.stat()
                    rel = os.path.relpath(e.path, base).replace(os.sep, "/")
                    yield f"{rel}:{st.st_size}:{st.st_mtime_ns};"


# The generated code depends on the code generator itself: its source is part of the version.
VERSION = "codegen-6+" + source_digest(_PACKAGE)


def toolchain_digest() -> str:
    """The hash of the whole front end and compiler (for caches keyed by source files)."""
    root = _PACKAGE.parent.parent
    return source_digest(root / "compiler", root / "pshev_dsl")


def cache_dir() -> Path:
    root = os.environ.get("PSHEV_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "pshev"


NOTES: list = []  # what the cache noticed (an unreadable or untrusted entry), to be shown


def note(text: str) -> None:
    if text not in NOTES:
        NOTES.append(text)


def take_notes() -> list:
    """The notes since the last call (the runtime adds them to a run's statistics)."""
    out = NOTES[:]
    NOTES.clear()
    return out


def _path(key: str) -> Path:
    return cache_dir() / f"{key}.pkl"


def untrusted(path: Path) -> str:
    """Why `path` must not be loaded or imported ('' if it may): it or a folder above it, up
    to the cache directory, belongs to another user or is writable by group or others."""
    if not hasattr(os, "getuid"):
        return ""
    path, root = Path(path).absolute(), cache_dir().absolute()
    chain = [path] + [p for p in path.parents if p == root or root in p.parents]
    if root not in chain:
        chain = [path, path.parent]
    for p in chain:
        try:
            st = p.stat()
        except OSError:
            continue
        if st.st_uid != os.getuid():
            return f"{p} belongs to another user"
        if st.st_mode & 0o022:
            return f"{p} is writable by group or others (chmod go-w it)"
    return ""


def untrusted_files(folder: Path) -> str:
    """`untrusted` for every entry of a folder already found trusted ('' if all may be
    loaded): one scandir and a stat each, so a cache of many libraries costs little."""
    if not hasattr(os, "getuid"):
        return ""
    uid = os.getuid()
    with os.scandir(folder) as entries:
        for e in entries:
            try:
                st = e.stat()
            except OSError:
                continue
            if st.st_uid != uid:
                return f"{e.path} belongs to another user"
            if st.st_mode & 0o022:
                return f"{e.path} is writable by group or others (chmod go-w it)"
    return ""


def make_dir(folder: Path) -> None:
    """Create a cache folder (and its parents) private to the user."""
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)


def load_cached(key: str):
    """The CompiledModel stored under `key`, or None (missing, unreadable, untrusted or
    stale); an unreadable or untrusted entry is noted."""
    path = _path(key)
    if not path.exists():
        return None
    problem = untrusted(path)
    if problem:
        note(f"the cached model {path.name} was not loaded ({problem}); compiled it again")
        return None
    try:
        with open(path, "rb") as f:
            compiled = pickle.load(f)
    except Exception as e:  # noqa: BLE001 -- any damage means: compile again
        note(f"the cache entry {path} is unreadable ({type(e).__name__}); compiled it again")
        return None
    if getattr(compiled, "version", None) != VERSION:
        return None
    return compiled


def store(compiled, key: str | None = None) -> Path | None:
    """Write `compiled` under `key` (default: its own key); None if the cache is unwritable
    or untrusted."""
    path = _path(key or compiled.key)
    try:
        make_dir(path.parent)
        if untrusted(path.parent):
            return None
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


def _canon_any(e, out: list) -> None:
    """Append a canonical rendering of any part of the model: dataclasses field by field
    (so that a new field of the IR is part of the key without being listed here),
    mappings and sets in a sorted order, sympy expressions and plain values by _canon."""
    if dataclasses.is_dataclass(e) and not isinstance(e, type):
        out.append(type(e).__name__ + "{")
        for f in dataclasses.fields(e):
            out.append(f.name + "=")
            _canon_any(getattr(e, f.name), out)
            out.append(";")
        out.append("}")
    elif isinstance(e, dict) or hasattr(e, "items") and hasattr(e, "keys"):
        items = sorted((_text(k), _text(v)) for k, v in e.items())
        out.append("{" + ",".join(f"{k}:{v}" for k, v in items) + "}")
    elif isinstance(e, (set, frozenset)):
        out.append("set(" + ",".join(sorted(_text(v) for v in e)) + ")")
    elif isinstance(e, (tuple, list)):
        out.append("[")
        for a in e:
            _canon_any(a, out)
            out.append(",")
        out.append("]")
    else:
        _canon(e, out)


def _text(e) -> str:
    out: list = []
    _canon_any(e, out)
    return "\x1f".join(out)


def canonical_text(causal) -> str:
    """Everything the generated code depends on: the versions, then the CausalModel (with
    its DAE) as a whole."""
    out: list = [VERSION, _sympy_version()]
    _canon_any(causal, out)
    return "\x1f".join(out)


def causal_key(causal) -> str:
    return hashlib.sha256(canonical_text(causal).encode("utf-8")).hexdigest()


def _sympy_version() -> str:
    import sympy

    return sympy.__version__
