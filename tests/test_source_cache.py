"""The source-level cache of a warm run: its key is the source files' bytes and the options, it
imports no parser or symbolic code, and an edit of the model, of a library file it uses, or
of pshev itself misses."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from compiler.codegen import cache as cache_module
from pshev_dsl import api
from helpers import PROJECT_ROOT as ROOT

MAIN = ("model Main\n  parameter Real a = Gains.k;\n  Real x(start = 1, fixed = true);\n"
        "equation\n  der(x) = -a*x;\nend Main;\n")
GAINS = "package Gains\n  constant Real k = {k};\nend Gains;\n"


@pytest.fixture
def files(tmp_path, monkeypatch):
    """A model in main.pshev reading Gains.k from a library folder on PSHEV_PATH."""
    monkeypatch.setenv("PSHEV_CACHE", str(tmp_path / "cache"))
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "Gains.pshev").write_text(GAINS.format(k=2))
    monkeypatch.setenv("PSHEV_PATH", str(lib))
    main = tmp_path / "main.pshev"
    main.write_text(MAIN)
    return main, lib / "Gains.pshev"


def run(main) -> tuple:
    """(the decay rate of x, whether the compiled model came from the cache)."""
    m = api.load(str(main))
    res = m.simulate(stop=1.0, interval=0.5, progress=False)
    return -float(np.log(res["x"][-1])), "flat" not in m._stages


def test_a_warm_run_is_a_hit_until_the_model_file_changes(files):
    main, _ = files
    assert run(main) == (pytest.approx(2, rel=1e-5), False)
    assert run(main) == (pytest.approx(2, rel=1e-5), True)
    main.write_text(MAIN.replace("-a*x", "-3*a*x"))  # same folder, same name: its bytes
    assert run(main) == (pytest.approx(6, rel=1e-5), False)
    assert run(main) == (pytest.approx(6, rel=1e-5), True)


def test_an_edited_library_file_the_model_uses_misses(files):
    main, gains = files
    assert run(main)[0] == pytest.approx(2, rel=1e-5)
    stamp = os.stat(gains.parent).st_mtime_ns
    gains.write_text(GAINS.format(k=5))  # in place: the folder's listing is unchanged
    os.utime(gains.parent, ns=(stamp, stamp))
    assert run(main) == (pytest.approx(5, rel=1e-5), False)


def test_another_pshev_version_or_compiler_source_misses(files, monkeypatch):
    main, _ = files
    assert run(main)[1] is False and run(main)[1] is True
    monkeypatch.setattr(api, "VERSION", "pshev-0.0.0-other")
    assert run(main)[1] is False
    digest = cache_module.toolchain_digest()
    monkeypatch.setattr(cache_module, "toolchain_digest", lambda: digest + "x")
    assert run(main)[1] is False  # the front end's or compiler's sources changed
    assert run(main)[1] is True


def test_the_source_digest_sees_an_edit_and_a_new_file(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "g.lark").write_text("start: 'a'\n")
    (pkg / "notes.txt").write_text("not code\n")
    first = cache_module.source_digest(pkg)
    assert cache_module.source_digest(pkg) == first
    (pkg / "notes.txt").write_text("other\n")  # not a source
    assert cache_module.source_digest(pkg) == first
    st = os.stat(pkg / "sub" / "g.lark")
    os.utime(pkg / "sub" / "g.lark", ns=(st.st_atime_ns, st.st_mtime_ns + 1))
    second = cache_module.source_digest(pkg)
    assert second != first
    (pkg / "sub" / "b.py").write_text("")
    assert cache_module.source_digest(pkg) not in (first, second)


def test_a_warm_process_imports_no_parser_or_symbolic_code(files, tmp_path):
    """`pshev simulate FILE --out X.csv` on a warm cache: no lark, sympy, networkx, scipy, nor
    the AST or the library search; the CSV holds the cached model's result."""
    main, _ = files
    out = tmp_path / "x.csv"
    code = ("import sys, json; from pshev_dsl.cli import main; status = main(sys.argv[1:]); "
            "print(json.dumps([status, sorted(m for m in sys.modules)]))")
    argv = [sys.executable, "-c", code, "simulate", str(main), "--out", str(out), "--quiet",
            "--stop", "1", "--interval", "0.5"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    subprocess.run(argv, env=env, check=True, capture_output=True)  # fills the cache
    done = subprocess.run(argv, env=env, check=True, capture_output=True, text=True)
    status, modules = json.loads(done.stdout.splitlines()[-1])
    assert status == 0
    loaded = {m.split(".")[0] for m in modules} | set(modules)
    for name in ("lark", "sympy", "networkx", "scipy", "matplotlib", "numba",
                 "pshev_dsl.ast", "pshev_dsl.library", "pshev_dsl.parser", "compiler.flatten",
                 "pshev_dsl.commands.mt"):
        assert name not in loaded, name
    rows = out.read_text().splitlines()
    assert [float(v) for v in rows[-1].split(",")[:2]] == [1.0, pytest.approx(np.exp(-2),
                                                                              rel=1e-5)]


THREADS = ("import os, sys; from pshev_dsl.cli import one_blas_thread; one_blas_thread(); "
           "import numpy; print(os.environ.get('OPENBLAS_NUM_THREADS'), "
           "len(os.listdir('/proc/self/task')))")


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux /proc")
@pytest.mark.parametrize("given", [None, "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"])
def test_the_command_runs_openblas_on_one_thread_unless_told(given):
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS",
                                                           "GOTO_NUM_THREADS",
                                                           "OMP_NUM_THREADS")}
    env["PYTHONPATH"] = str(ROOT)
    if given:
        env[given] = "2"
    out = subprocess.run([sys.executable, "-c", THREADS], env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    if given is None:
        assert out == ["1", "1"]  # the variable set, and numpy started no BLAS thread
    else:
        assert out[0] == ("2" if given == "OPENBLAS_NUM_THREADS" else "None")
