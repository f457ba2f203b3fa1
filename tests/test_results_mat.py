"""Result files: the .mat layout of Dymola/OpenModelica read back by DyMat equals the CSV;
the matrix order and type codes OpenModelica's reader requires; bracketed --vars names."""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from helpers import model_path, read_csv
from pshev_dsl.cli import main
from pshev_dsl.diagnostics import UsageError

DyMat = pytest.importorskip("DyMat")
CHAIN = model_path("chain.pshev")


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mat")
    common = ["simulate", CHAIN, "--stop", "0.5", "--interval", "0.01", "--quiet"]
    assert main(common + ["--out", str(tmp / "r.mat")]) == 0
    assert main(common + ["--out", str(tmp / "r.csv")]) == 0
    return tmp / "r.mat", read_csv(tmp / "r.csv")


def test_mat_read_by_dymat_equals_the_csv(written):
    mat, csv = written
    d = DyMat.DyMatFile(str(mat))
    names = [n for n in csv if n != "time"]
    assert set(names) <= set(d.names())
    for n in names:
        np.testing.assert_array_equal(d[n], csv[n], err_msg=n)  # both exact (repr / double)
        np.testing.assert_array_equal(d.abscissa(n, valuesOnly=True), csv["time"])
    assert len(csv["time"]) == 51


def test_mat_parameters_and_descriptions(written):
    d = DyMat.DyMatFile(str(written[0]))
    assert d.block("c") == 1 and d["c"][0] == 400.0 and d["springDamper[3].c"][0] == 400.0
    assert d.block("inertia[2].w") == 2
    assert d.description("inertia[2].w").endswith("[rad/s]")


def _headers(path) -> list:
    """(name, type code, rows, cols) of each MATLAB v4 matrix in file order: read here from the
    format itself (20-byte header: type, mrows, ncols, imagf, namelen; name; data)."""
    raw, out, at = path.read_bytes(), [], 0
    sizes = {0: 8, 1: 4, 2: 4, 3: 2, 4: 2, 5: 1}
    while at < len(raw):
        type_, rows, cols, imag, namelen = struct.unpack_from("<5i", raw, at)
        name = raw[at + 20:at + 20 + namelen - 1].decode()
        out.append((name, type_, rows, cols))
        at += 20 + namelen + rows * cols * sizes[(type_ % 100) // 10]
    return out


def test_mat_layout_is_the_one_openmodelica_reads(written):
    """OpenModelica's read_matlab4.c: Aclass, name, description, dataInfo, data_1, data_2 in
    this order; text as uint8 (type 51), dataInfo int32 (20), data double (0); Aclass 4 x 11;
    data_1 has 2 columns; data_2 has one row per trajectory and a column per time point."""
    h = _headers(written[0])
    assert [x[0] for x in h] == ["Aclass", "name", "description", "dataInfo", "data_1",
                                 "data_2"]
    assert [x[1] for x in h] == [51, 51, 51, 20, 0, 0]
    assert h[0][2:] == (4, 11) and h[3][2] == 4 and h[4][3] == 2 and h[5][3] == 51
    assert h[1][3] == h[2][3] == h[3][3]  # one column per variable
    raw = written[0].read_bytes()
    aclass = raw[27:27 + 44].decode()  # column-major text, as in the reader's magic number
    assert aclass == "A1 bt. ir1 na  Tj  re  ac  nt  so   r   y   "


def test_mat_bytes_are_what_scipy_savemat_writes(written, tmp_path):
    """Our numpy v4 writer against scipy.io: the matrices scipy reads back from our file,
    written again by scipy.io.savemat, give the same bytes."""
    import io

    import scipy.io
    back = scipy.io.loadmat(str(written[0]), chars_as_strings=False)
    matrices = {k: v for k, v in back.items() if not k.startswith("__")}
    assert list(matrices) == ["Aclass", "name", "description", "dataInfo", "data_1", "data_2"]
    assert matrices["data_2"].dtype == np.float64 and matrices["dataInfo"].dtype == np.int32
    buf = io.BytesIO()
    scipy.io.savemat(buf, matrices, format="4")
    assert buf.getvalue() == written[0].read_bytes()


def test_bracketed_names_match_literally(tmp_path):
    out = tmp_path / "w.csv"
    assert main(["simulate", CHAIN, "--stop", "0.1", "--quiet", "--out", str(out),
                 "--vars", "inertia[4].w", "inertia[*].phi"]) == 0
    names = sorted(read_csv(out))  # glob classes would have read [4] as the character '4'
    assert names == sorted(["time", "inertia[4].w"] + [f"inertia[{i}].phi" for i in range(1, 7)])


def test_save_by_suffix_and_unknown_suffix(tmp_path):
    from pshev_dsl import api
    res = api.load(CHAIN).simulate(stop=0.1, progress=False)
    res.save(tmp_path / "x.csv", ["inertia[1].w"])
    res.save(tmp_path / "x.mat", ["inertia[1].w"])
    d = DyMat.DyMatFile(str(tmp_path / "x.mat"))
    np.testing.assert_array_equal(d["inertia[1].w"], read_csv(tmp_path / "x.csv")["inertia[1].w"])
    with pytest.raises(UsageError, match="must end in .csv or .mat"):
        res.save(tmp_path / "x.txt")
    assert repr(res).startswith("<Result: ") and "<table>" in res._repr_html_()


def test_descriptions_follow_an_edit_of_the_source(tmp_path):
    """Descriptions are cached keyed by the sources' contents: an edit of a description
    alone shows in the next file."""
    src = tmp_path / "m.pshev"
    text = (Path(model_path("two_inertia.pshev"))).read_text()
    for label in ("Speed of inertia 2", "Load speed"):
        src.write_text(text.replace("Speed of inertia 2", label))
        out = tmp_path / "m.mat"
        assert main(["simulate", str(src), "--stop", "0.1", "--quiet", "--out", str(out)]) == 0
        assert DyMat.DyMatFile(str(out)).description("w_load") == label


def test_descriptions_from_a_cache_entry_written_before_them():
    """A cache entry whose meta has only inputs and structural names (written before the
    descriptions were kept) still gives the descriptions and outputs, from the flat model."""
    from pshev_dsl import api
    m = api.load(model_path("two_inertia.pshev"))
    m.compiled()
    m._meta = {"inputs": ["tau"], "structural": []}
    assert m.descriptions()["w_load"] == "Speed of inertia 2"
    assert m.interface() == (("tau",), ("w_load", "a_drive"))
