"""Result files in the Dymola/OpenModelica layout (MATLAB v4, 'binTrans').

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
read_matlab4.c, DyMat (the Python reader the tests use). The v4 container is five int32 and a
name per matrix, then its column-major data: written here with numpy, byte for byte what
scipy.io.savemat(format="4") writes (tests/test_results_mat.py), without the 0.3 s import of
scipy.io in a run that writes a .mat.
"""
from __future__ import annotations

import numpy as np

from pshev_dsl.diagnostics import UsageError
from compiler.runtime.result import matches

ACLASS = ("Atrajectory", "1.1", "", "binTrans")


def write(result, path, patterns=None, descriptions=None) -> None:
    """Write `result` (its selected trajectories and parameters) to the .mat file `path`."""
    traj, params = _selection(result, patterns)
    info = _data_info(result, traj, params)
    names = ["time", *traj, *params]
    text = [(descriptions or {}).get(n, "") for n in names]
    t = result.time
    span = (t[0], t[-1]) if len(t) else (0.0, 0.0)
    data_1 = np.array([span] + [(result.parameters[p],) * 2 for p in params], dtype=float)
    columns = [result._index[n] for n in traj]
    kept = sorted(set(columns), key=columns.index)
    # data_2 is n_traj x n_points; its column-major bytes are the points' rows, time first
    points = np.column_stack([t, result.values[:, kept]]) if kept else t[:, None]
    matrices = {"Aclass": _text_rows(ACLASS), "name": _text_columns(names),
                "description": _text_columns(text), "dataInfo": info, "data_1": data_1}
    with open(path, "wb") as f:
        for name, arr in matrices.items():
            _write_matrix(f, name, arr.shape, arr.dtype, arr.tobytes(order="F"))
        points = np.ascontiguousarray(points, dtype="<f8")
        _write_matrix(f, "data_2", points.shape[::-1], points.dtype, points.tobytes())


MAT4_TYPES = {"f8": 0, "i4": 2, "u1": 5, "S1": 5}  # MATLAB v4 precision codes (P)


def _write_matrix(f, name: str, shape, dtype, data: bytes) -> None:
    """One v4 matrix: (MOPT, rows, columns, imagf, name length), the name, the data; little
    endian (M = 0), a char matrix (T = 1) for text."""
    mopt = 10 * MAT4_TYPES[dtype.str[1:]] + (1 if dtype.kind == "S" else 0)
    f.write(np.array([mopt, shape[0], shape[1], 0, len(name) + 1], dtype="<i4").tobytes())
    f.write(name.encode("latin-1") + b"\0")
    f.write(data)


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
