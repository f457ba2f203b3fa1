"""The library path: finds classes by qualified name in .pshev and .mo files, Modelica-style.

Roots, searched in this order: the folders of PSHEV_PATH, then the bundled models folder, then
the folders of MODELICAPATH (each variable a list separated by ':', ';' on Windows).  The
bundled library comes before MODELICAPATH because other tools put their own full copy of the
MSL there (with external C code pshev cannot run); PSHEV_PATH is pshev's own and can override
anything.  In a root, `X.pshev` or `X.mo` holds the top-level class X, and a folder `X/` with
`X/package.pshev` or `X/package.mo` is the package X, inside which each `Y.pshev`, `Y.mo` or
sub-folder `Y/` (with its own package file) is the class X.Y.  A top-level folder or file may
carry a version after a space (`Modelica 4.0.0/`, as tools install them); the exact name comes
first, else the highest version.  Two files for one class (`Y.mo` and `Y.pshev`, or `Y.mo` and
`Y/`) are an error, as is a `within` clause that names another place than the file's, or a file
that defines other classes besides its own.  A package folder's `package.order` (one name a
line) orders its classes; a line that names no class there is an error.  The first root that
has a top-level name owns it entirely (packages are not merged across roots).  Files are read
lazily, only when a name inside them is asked for, and each at most once.  Classes nested
inside a class are found through `ClassDef.elements`.

Files given on the command line are added with `add_file`; their classes (placed by `within`)
are found before the library's.
"""
from __future__ import annotations

import difflib
import os
import re
from pathlib import Path
from typing import Optional

from . import ast
from .libpath import bundled_models, default_paths  # noqa: F401 -- the roots, re-exported
from .diagnostics import NameLookupError, ParseError, Span, UsageError, register_source

PACKAGE_FILES = ("package.pshev", "package.mo")
SUFFIXES = (".pshev", ".mo")
ORDER_FILE = "package.order"


class _Entry:
    """A class found on the path: its definition, for a package folder the folder, and the
    file it is stored in (None for a class nested in another)."""

    __slots__ = ("cls", "folder", "path")

    def __init__(self, cls: ast.ClassDef, folder: Optional[Path], path: Optional[Path] = None):
        self.cls, self.folder, self.path = cls, folder, path


class Library:
    """Classes by qualified name, from the library path and from files added by the user."""

    def __init__(self, paths=None):
        self.paths = [Path(p) for p in (default_paths() if paths is None else paths)]
        self._parsed: dict[Path, ast.StoredDefinition] = {}
        self._order: list[Path] = []
        self._entries: dict[str, Optional[_Entry]] = {}
        self._added: dict[str, ast.ClassDef] = {}
        self.parse_seconds = 0.0  # wall time spent parsing files (the compile phases report it)

    # ---------------------------------------------------------- public API
    def lookup(self, qualified_name: str) -> Optional[ast.ClassDef]:
        """The class called e.g. 'Rotational.Components.Inertia', or None if there is none."""
        parts = [p for p in qualified_name.lstrip(".").split(".") if p]
        if not parts:
            return None
        found = self._lookup_added(parts)
        if found is not None:
            return found
        entry = self._entry(parts)
        return entry.cls if entry is not None else None

    def add_file(self, path) -> ast.StoredDefinition:
        """Parse a user's file; its classes become findable (under its `within` prefix)."""
        sd = self._parse(Path(path).resolve())
        prefix = f"{sd.within}." if sd.within else ""
        for cls in sd.classes:
            self._added[prefix + cls.name] = cls
        return sd

    def files_used(self) -> list[str]:
        """Every file read so far, in the order it was first read."""
        return [str(p) for p in self._order]

    def candidates(self, name: str) -> list[str]:
        """Qualified names that the (perhaps misspelt) `name` may have meant, best first, for
        "did you mean" hints: for 'A.B.Cx', the classes in A.B whose names are close to 'Cx'
        or start with it; if A.B itself does not exist, the hints for A.B.  A name ending in
        '.' (or '') lists everything in that scope."""
        if not name or name.endswith("."):
            return self.children(name.rstrip("."))
        scope, _, last = name.strip(".").rpartition(".")
        if scope and self.lookup(scope) is None:
            return self.candidates(scope)
        by_lower = {}
        for qname in self.children(scope):
            by_lower.setdefault(qname.rpartition(".")[2].lower(), qname)
        key = last.lower()
        close = difflib.get_close_matches(key, list(by_lower), n=5, cutoff=0.6)
        starting = sorted(s for s in by_lower if s.startswith(key))
        ordered = dict.fromkeys(close + starting)
        return [by_lower[s] for s in ordered if by_lower[s].rpartition(".")[2] != last]

    def children(self, scope: str = "") -> list[str]:
        """Qualified names of the classes directly inside `scope` ('' = the top level): those
        its package.order lists, in its order, then the others sorted.  Lists folders
        without reading the files in them."""
        scope = scope.strip(".")
        names = set()
        for qname in self._added:
            parent, _, _ = qname.rpartition(".")
            if parent == scope:
                names.add(qname)
        if not scope:
            for root in self.paths:
                names.update(n.partition(" ")[0] for n in self._folder_names(root))
            return sorted(names)
        prefix = scope + "."
        cls = self.lookup(scope)
        if cls is not None:
            names.update(prefix + e.name for e in cls.elements if isinstance(e, ast.ClassDef))
        entry = self._entries.get(scope)
        if entry is not None and entry.folder is not None:
            names.update(prefix + n for n in self._folder_names(entry.folder))
        first = [prefix + n for n in self.order(scope) if prefix + n in names]
        return first + sorted(names - set(first))

    # ---------------------------------------------------------- user files
    def _lookup_added(self, parts) -> Optional[ast.ClassDef]:
        for i in range(len(parts), 0, -1):
            cls = self._added.get(".".join(parts[:i]))
            if cls is not None:
                return _nested(cls, parts[i:])
        return None

    # ---------------------------------------------------------- the path
    def _entry(self, parts) -> Optional[_Entry]:
        key = ".".join(parts)
        if key in self._entries:
            return self._entries[key]
        if len(parts) == 1:
            entry = self._top_level(parts[0])
        else:
            parent = self._entry(parts[:-1])
            entry = self._child(parent, parts[-1], key) if parent is not None else None
        self._entries[key] = entry
        return entry

    def _top_level(self, name: str) -> Optional[_Entry]:
        for root in self.paths:
            entry = self._in_folder(root, name, name)
            if entry is None:
                versioned = _versioned(root, name)
                entry = self._in_folder(root, versioned, name) if versioned else None
            if entry is not None:
                return entry
        return None

    def _child(self, parent: _Entry, name: str, qname: str) -> Optional[_Entry]:
        nested = parent.cls.element_named(name)
        in_folder = self._in_folder(parent.folder, name, qname) if parent.folder else None
        if isinstance(nested, ast.ClassDef):
            if in_folder is not None:
                raise NameLookupError(f"'{qname}' is defined twice: in the package file and "
                                      f"in '{in_folder.path}'", nested.span)
            return _Entry(nested, None)
        return in_folder

    def _in_folder(self, folder: Path, name: str, qname: str) -> Optional[_Entry]:
        """The class `qname` stored as `folder/name/package.*` or `folder/name.*`, or None."""
        found = [folder / name / p for p in PACKAGE_FILES if _is_file(folder / name / p)]
        found += [folder / (name + s) for s in SUFFIXES if _is_file(folder / (name + s))]
        if len(found) > 1:
            shown = " and ".join(f"'{f}'" for f in found)
            raise NameLookupError(f"the class '{qname}' is stored twice: {shown}; keep one")
        if not found:
            return None
        path = found[0]
        package = path.name in PACKAGE_FILES
        entry = _Entry(self._class_in(path, qname), path.parent if package else None, path)
        if package:
            self._check_order(entry, qname)
        return entry

    def _class_in(self, path: Path, qname: str) -> ast.ClassDef:
        """The one class that the file at `path` holds for `qname`; its `within` must name
        the package the file is in."""
        sd = self._parse(path)
        name = qname.rpartition(".")[2]
        _check_within(sd, path, qname)
        mine = [cls for cls in sd.classes if cls.name == name]
        if not mine:
            defined = ", ".join(f"'{c.name}'" for c in sd.classes) or "no class"
            span = sd.classes[0].span if sd.classes else sd.span
            raise NameLookupError(f"'{path}' should define the class '{name}' (for '{qname}'), "
                                  f"but defines {defined}", span)
        others = [cls for cls in sd.classes if cls.name != name]
        if others:
            raise NameLookupError(f"'{path}' stores the class '{qname}' and may define no other "
                                  f"class beside it; move '{others[0].name}' into a file of its "
                                  "own or inside it", others[0].span)
        return mine[0]

    # ---------------------------------------------------------- package.order
    def order(self, qname: str) -> list[str]:
        """The names of a package folder's `package.order`, in its order ([] without one)."""
        entry = self._entry([p for p in qname.split(".") if p])
        if entry is None or entry.folder is None:
            return []
        return [n for n, _ in self._order_lines(entry.folder / ORDER_FILE)]

    def _check_order(self, entry: _Entry, qname: str) -> None:
        """Each line of package.order must name a class of the package (file, folder or
        nested class), once; a misspelt line would otherwise be dropped unseen."""
        path = entry.folder / ORDER_FILE
        lines = self._order_lines(path)
        if not lines:
            return
        known = set(self._folder_names(entry.folder)) | {
            e.name for e in entry.cls.elements if isinstance(e, (ast.ClassDef, ast.Component))}
        seen = set()
        for name, span in lines:
            if name in seen:
                raise NameLookupError(f"'{name}' is listed twice in {ORDER_FILE}", span)
            seen.add(name)
            if name not in known:
                near = difflib.get_close_matches(name, sorted(known), n=3)
                hint = (f"did you mean: {', '.join(near)}?",) if near else ()
                raise NameLookupError(f"{ORDER_FILE} lists '{name}', but the package "
                                      f"'{qname}' has no such class (no file '{name}.mo', "
                                      f"'{name}.pshev' or folder '{name}/')", span, hint)

    def _order_lines(self, path: Path) -> list:
        """((name, span), ...) of the non-blank lines of a package.order file."""
        if not _is_file(path):
            return []
        try:
            text = path.read_text(encoding="utf-8-sig")
        except (OSError, UnicodeDecodeError) as e:
            raise UsageError(f"cannot read '{path}': {e}") from None
        if path not in self._order:
            self._order.append(path)
            register_source(str(path), text)
        out = []
        for k, line in enumerate(text.split("\n"), start=1):
            name = line.strip()
            if not name:
                continue
            col = line.index(name) + 1
            span = Span(str(path), k, col, k, col + len(name))
            if not _IDENT.fullmatch(name):
                raise ParseError(f"{ORDER_FILE}: '{name}' is not a class name (one name a "
                                 "line)", span)
            out.append((name, span))
        return out

    def _parse(self, path: Path) -> ast.StoredDefinition:
        key = path.resolve()
        sd = self._parsed.get(key)
        if sd is None:
            if not _is_file(path):
                raise UsageError(f"no such file: '{path}'")
            import time

            from .parser import parse_file

            t0 = time.perf_counter()
            sd = parse_file(path)
            self.parse_seconds += time.perf_counter() - t0
            self._parsed[key] = sd
            self._order.append(path)
        return sd

    @staticmethod
    def _folder_names(folder: Path) -> list[str]:
        try:
            children = list(folder.iterdir())
        except OSError:
            return []
        names = []
        for child in children:
            if child.suffix in SUFFIXES and child.name not in PACKAGE_FILES and _is_file(child):
                names.append(child.stem)
            elif any(_is_file(child / p) for p in PACKAGE_FILES):
                names.append(child.name)
        return names


_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_VERSION = re.compile(r"\d+(\.\d+)*")


def _versioned(root: Path, name: str) -> Optional[str]:
    """The entry `name VERSION` (folder, or file with a suffix) of a root with the highest
    version, or None."""
    try:
        children = [c.name for c in root.iterdir()]
    except OSError:
        return None
    best = None
    for child in children:
        stem = next((child[:-len(s)] for s in SUFFIXES if child.endswith(s)), child)
        head, _, version = stem.partition(" ")
        if head != name or not version:
            continue
        numbers = _VERSION.match(version)
        key = tuple(int(x) for x in numbers.group(0).split(".")) if numbers else ()
        if best is None or (key, version) > best[0]:
            best = ((key, version), stem)
    return best[1] if best else None


def _check_within(sd: ast.StoredDefinition, path: Path, qname: str) -> None:
    """A library file's `within` (if it has one) must name the package it is stored in."""
    parent = qname.rpartition(".")[0]
    if sd.within is None or sd.within == parent:
        return
    should = f"'within {parent};'" if parent else "'within;' (or no within clause)"
    said = f"within {sd.within}" if sd.within else "within"
    raise NameLookupError(f"'{said};' does not match the place of this file: it stores "
                          f"'{qname}', so it should say {should}",
                          sd.within_span or sd.span)


def _is_file(path: Path) -> bool:
    """Whether `path` is a file; False for names the system cannot look up (too long, ...)."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def _nested(cls: Optional[ast.ClassDef], parts) -> Optional[ast.ClassDef]:
    """The class `parts` (a.b.c) nested inside `cls` through its elements, or None."""
    for name in parts:
        if cls is None:
            return None
        found = cls.element_named(name)
        cls = found if isinstance(found, ast.ClassDef) else None
    return cls
