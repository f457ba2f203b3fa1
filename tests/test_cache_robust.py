"""The compile cache: damaged or untrusted entries are compiled again (with a note),
--no-cache never reads it, the key covers assert(), numba's cache lives under it."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from pshev_dsl import api, cli
from pshev_dsl.diagnostics import SimulationError
from compiler.codegen import cache
from compiler.runtime import native

DECAY = """model Decay
  Real x(start = 1, fixed = true);
equation
  der(x) = -x;{extra}
end Decay;
"""


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PSHEV_CACHE", str(tmp_path / "cache"))
    cache.take_notes()


def write(tmp_path, extra="") -> str:
    path = tmp_path / "decay.pshev"
    path.write_text(DECAY.format(extra=extra))
    return str(path)


def run(path, **kw):
    res = api.load(path).simulate(stop=1.0, method="LSODA", tolerance=1e-8, progress=False,
                                  **kw)
    np.testing.assert_allclose(res["x"], np.exp(-res.time), rtol=1e-5)
    return res


def cache_root(tmp_path) -> Path:
    return tmp_path / "cache"


def test_a_garbage_pickle_is_compiled_again_with_a_note(tmp_path):
    path = write(tmp_path)
    run(path)
    pickles = list(cache_root(tmp_path).glob("*.pkl"))
    assert pickles
    for p in pickles:
        p.write_bytes(b"garbage\n")
    res = run(path)
    assert any("unreadable" in n and "compiled it again" in n for n in res.stats.notes)
    res = run(path)  # the entry was rewritten: no note any more
    assert not any("unreadable" in n for n in res.stats.notes)


@pytest.mark.parametrize("text", ["[]", "null", '{"deps": 3}', "{not json"])
def test_a_damaged_index_entry_is_compiled_again_with_a_note(tmp_path, text):
    path = write(tmp_path)
    run(path)
    entries = list((cache_root(tmp_path) / "index").glob("*.json"))
    assert entries
    for e in entries:
        e.write_text(text)
    res = run(path)
    assert any("damaged" in n for n in res.stats.notes)


def test_no_cache_never_reads_the_cache(tmp_path, capsys):
    path = write(tmp_path)
    run(path)
    for p in cache_root(tmp_path).rglob("*"):
        if p.is_file() and p.suffix in (".pkl", ".json"):
            p.write_bytes(b"garbage")
    out = tmp_path / "out.csv"
    assert cli.main(["simulate", path, "--no-cache", "--method", "LSODA", "--out",
                     str(out)]) == 0
    assert "unreadable" not in capsys.readouterr().err
    assert out.exists()


def test_the_key_covers_assertions_a_new_assert_fires_on_a_warm_cache(tmp_path):
    path = write(tmp_path)
    run(path)
    write(tmp_path, '\n  assert(x > 0.5, "x fell below 0.5");')
    with pytest.raises(SimulationError, match="x fell below 0.5") as err:
        api.load(path).simulate(stop=1.0, progress=False)
    assert "0.69" in str(err.value)  # exp(-t) = 0.5 at t = ln 2


def test_the_key_covers_the_assertion_message(tmp_path):
    path = write(tmp_path, '\n  assert(x > 0.5, "first");')
    key1 = cache.causal_key(api.load(path).causal())
    write(tmp_path, '\n  assert(x > 0.5, "second");')
    assert cache.causal_key(api.load(path).causal()) != key1


def test_a_group_writable_cache_is_not_loaded(tmp_path):
    path = write(tmp_path)
    run(path)
    os.chmod(cache_root(tmp_path), 0o775)
    assert cache.untrusted(next(cache_root(tmp_path).glob("*.pkl")))
    res = run(path)
    assert any("writable by group or others" in n for n in res.stats.notes)


@pytest.mark.skipif(not hasattr(os, "getuid") or os.getuid() != 0,
                    reason="giving a file to another user needs root")
def test_an_entry_of_another_user_is_not_loaded(tmp_path):
    path = write(tmp_path)
    run(path)
    for p in cache_root(tmp_path).glob("*.pkl"):
        os.chown(p, 65534, -1)
    res = run(path)
    assert any("belongs to another user" in n for n in res.stats.notes)


def test_numba_caches_under_the_pshev_cache_not_in_the_package(tmp_path, monkeypatch):
    pytest.importorskip("numba")
    monkeypatch.setenv("PSHEV_BACKEND", "numba")
    from compiler.runtime import dopri5

    package = Path(dopri5.__file__).resolve().parent
    loop_cache = Path(dopri5.locate_addresses._cache._cache_path).resolve()
    assert package not in loop_cache.parents
    path = write(tmp_path)
    api.load(path).simulate(stop=1.0, method="DOPRI5", progress=False)
    assert Path(os.environ["NUMBA_CACHE_DIR"]) == cache_root(tmp_path) / "numba"
    assert list((cache_root(tmp_path) / "numba").rglob("*.nbi"))
    assert not list((cache_root(tmp_path) / "native").rglob("*.nbi"))


def test_an_untrusted_numba_cache_compiles_in_a_private_folder(tmp_path, monkeypatch):
    pytest.importorskip("numba")
    monkeypatch.setenv("PSHEV_BACKEND", "numba")
    (cache_root(tmp_path) / "numba").mkdir(parents=True)
    os.chmod(cache_root(tmp_path) / "numba", 0o777)
    assert native.root() != cache_root(tmp_path)
    assert any("not loaded from the cache" in n for n in cache.take_notes())
    res = api.load(write(tmp_path)).simulate(stop=1.0, method="DOPRI5", progress=False)
    np.testing.assert_allclose(res["x"], np.exp(-res.time), rtol=1e-5)


def test_the_grammar_cache_of_a_writable_folder_is_not_loaded(tmp_path, monkeypatch):
    """lark's parser tables are a pickle: in a group/world-writable cache folder, or as a
    world-writable file, they are neither read nor written (the tables are built in memory)."""
    import os

    from pshev_dsl import parser

    package = tmp_path / "package"  # an installation of another user's: not private
    package.mkdir(mode=0o777)
    os.chmod(package, 0o777)
    monkeypatch.setattr(parser, "_tables_folder", lambda: package)
    folder = tmp_path / "shared"
    folder.mkdir()
    monkeypatch.setenv("PSHEV_CACHE", str(folder))
    assert parser._grammar_cache().startswith(str(folder))  # private: used
    os.chmod(folder, 0o777)
    assert parser._grammar_cache() is False
    os.chmod(folder, 0o700)
    path = parser._grammar_cache()
    open(path, "wb").write(b"not a pickle")
    os.chmod(path, 0o666)
    assert parser._grammar_cache() is False


def test_the_grammar_tables_live_with_the_toolchain_not_the_model_cache(tmp_path, monkeypatch):
    """A private folder beside the parser (its __pycache__) holds the tables, whatever
    PSHEV_CACHE says, so a new or emptied model cache does not build them again."""
    from pshev_dsl import parser

    package = tmp_path / "package"
    monkeypatch.setattr(parser, "_tables_folder", lambda: package)
    for cache in ("a", "b"):
        monkeypatch.setenv("PSHEV_CACHE", str(tmp_path / cache))
        assert parser._grammar_cache().startswith(str(package))
