"""The library path's roots (PSHEV_PATH, the bundled models, MODELICAPATH), without the parser.

pshev_dsl/library.py searches them; the source-level cache (pshev_dsl/api.py) needs only the
roots, so a warm run finds them without importing the AST or lark.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Optional


def bundled_models() -> Optional[Path]:
    """The models shipped with pshev: models/ of a source checkout, else the installed copy."""
    checkout = Path(__file__).resolve().parent.parent
    if (checkout / "models").is_dir() and (checkout / "pyproject.toml").is_file():
        return checkout / "models"
    try:
        from importlib.resources import files

        installed = Path(str(files("pshev_dsl") / "stdlib"))
    except (ModuleNotFoundError, TypeError, ValueError):
        return None
    return installed if installed.is_dir() else None


def default_paths() -> list[Path]:
    """PSHEV_PATH's folders (in order), then the bundled models, then MODELICAPATH's."""
    paths = _env_paths("PSHEV_PATH")
    bundled = bundled_models()
    if bundled is not None:
        paths.append(bundled)
    return paths + _env_paths("MODELICAPATH")


def _env_paths(variable: str) -> list[Path]:
    return [Path(p) for p in os.environ.get(variable, "").split(os.pathsep) if p]
