"""Result files in the Dymola/OpenModelica layout (MATLAB v4, 'binTrans'), written by scipy.io.

The six matrices, in the order OpenModelica's reader requires them:

    Aclass       4 x 11 text: 'Atrajectory', '1.1', '', 'binTrans'
    name         text, one column per variable (time first), padded with blanks
    description  text, one column per variable
    dataInfo     int32, 4 x n: (block, signed row, 0 = interpolate linearly, -1/0 = undefined
                 outside the time range / constant); block 0 is time (the abscissa), block 1
                 the parameters (data_1), block 2 the trajectories (data_2)
    data_1       double, n_par x 2: row 1 is (start time, stop time), then one row per
                 parameter (its value twice)
    data_2       double, n_traj x n_points: row 1 is time, then one row per distinct
                 trajectory; aliases of one variable share their row

References: the Dymola user manual (section "Result file format"), OpenModelica's
read_matlab4.c, DyMat (the Python reader the tests use).
"""
from __future__ import annotations

import numpy as np

from pshev_dsl.diagnostics import UsageError
from compiler.runtime.result import matches

ACLASS = ("Atrajectory", "1.1", "", "binTrans")


def write(result, path, patterns=None, descriptions=None) -> None:
    """Write `result` (its selected trajectories and parameters) to the .mat file `path`."""
    import scipy.io

    traj, params = _selection(result, patterns)
    info = _data_info(result, traj, params)
    names = ["time", *traj, *params]
    text = [(descriptions or {}).get(n, "") for n in names]
    t = result.time
    span = (t[0], t[-1]) if len(t) else (0.0, 0.0)
    data_1 = np.array([span] + [(result.parameters[p],) * 2 for p in params], dtype=float)
    columns = [result._index[n] for n in traj]
    kept = sorted(set(columns), key=columns.index)
    data_2 = np.vstack([t[None, :], result.values[:, kept].T]) if kept else t[None, :]
    matrices = {"Aclass": _text_rows(ACLASS), "name": _text_columns(names),
                "description": _text_columns(text), "dataInfo": info,
                "data_1": data_1, "data_2": np.asarray(data_2, dtype=float)}
    scipy.io.savemat(path, matrices, format="4")


def _selection(result, patterns):
    """(trajectory names, parameter names) matching any of the glob patterns (all: none)."""
    params = [p for p in result.parameters if p not in result._index]
    if not patterns:
        return list(result.names), params
    chosen = set()
    for pat in patterns:
        hits = [n for n in (*result.names, *params) if matches(n, pat)]
        if not hits and pat != "time":
            raise UsageError(f"no variable matches '{pat}'")
        chosen.update(hits)
    return [n for n in result.names if n in chosen], [p for p in params if p in chosen]


def _data_info(result, traj, params) -> np.ndarray:
    """The dataInfo matrix: time, the trajectories, the parameters (in `name` order)."""
    columns = [result._index[n] for n in traj]
    row_of = {}
    for c in columns:
        row_of.setdefault(c, len(row_of) + 2)  # row 1 is time
    info = [(0, 1, 0, -1)]
    info += [(2, row_of[c], 0, -1) for c in columns]
    info += [(1, k + 2, 0, 0) for k in range(len(params))]
    return np.array(info, dtype=np.int32).T


def _encode(s: str) -> bytes:
    return s.encode("latin-1", errors="replace")


def _text_rows(strings) -> np.ndarray:
    """A char matrix with one string per row ('binNormal' text, for Aclass)."""
    width = max(1, max(len(_encode(s)) for s in strings))
    rows = [list(_encode(s).ljust(width)) for s in strings]
    return np.array(rows, dtype=np.uint8).view("S1")


def _text_columns(strings) -> np.ndarray:
    """A char matrix with one string per column ('binTrans' text, for name and description)."""
    return np.ascontiguousarray(_text_rows(strings).T)
