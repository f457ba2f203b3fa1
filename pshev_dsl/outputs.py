"""Where the commands write: output files and folders, checked before the work is done, and
write failures (a full disk, no permission) as UsageErrors instead of OSError tracebacks."""
from __future__ import annotations

import contextlib
import os

from .diagnostics import UsageError


def check_file(path: str, option: str = "--out") -> None:
    """A UsageError unless `path` names a file that can be created or replaced."""
    if os.path.isdir(path):
        raise UsageError(f"{option} '{path}' is a folder; give the name of the file to write")
    parent = os.path.dirname(path) or "."
    if not os.path.isdir(parent):
        what = "is a file, not a folder" if os.path.exists(parent) else "does not exist"
        raise UsageError(f"{option} '{path}': the folder '{parent}' {what}")


def folder(path: str, option: str = "--out") -> None:
    """Create the folder `path` (and its parents) or raise a UsageError saying why not."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise UsageError(f"{option} '{path}' is a file, not a folder")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as e:
        raise UsageError(f"{option} '{path}': cannot create the folder "
                         f"({e.strerror or e})") from None


@contextlib.contextmanager
def writing(path: str):
    """Turn an OSError raised while writing to `path` into a UsageError."""
    try:
        yield
    except OSError as e:
        if isinstance(e, BrokenPipeError):
            raise
        raise UsageError(f"cannot write '{path}': {e.strerror or e}") from None
