"""Structural parameters set at simulation time (`--param`, `params=`): a Boolean condition of
a conditional component, an array size and an `annotation(Evaluate = true)` parameter are
flattened and compiled again for the new value, against analytic answers."""
from __future__ import annotations

import math
import subprocess
import sys

import pytest

from helpers import model_path, read_csv
from pshev_dsl import api
from pshev_dsl.diagnostics import PshevError

MODELS = model_path("lang_structural.pshev")


def run(model, **kw):
    kw.setdefault("progress", False)
    kw.setdefault("tolerance", 1e-10)
    kw.setdefault("method", "DOP853")
    return api.load(MODELS, model=model).simulate(**kw)


def test_a_false_condition_removes_the_component():
    on = run("Damped")
    assert on["w"][-1] == pytest.approx(math.exp(-2.0), abs=1e-8)
    off = run("Damped", params={"useDamper": False})
    assert "tau_d" not in off.names and off["w"][-1] == pytest.approx(1.0, abs=1e-12)
    again = run("Damped", params={"useDamper": True, "d": 1.0})  # d stays a runtime parameter
    assert again["w"][-1] == pytest.approx(math.exp(-1.0), abs=1e-8)


def test_an_array_size_is_compiled_for_its_new_value():
    for n in (2, 4):
        res = run("Chain", params={"n": n})
        assert f"x[{n}]" in res.names and f"x[{n + 1}]" not in res.names
        exact = 1 - math.exp(-1.0) * sum(1 / math.factorial(k) for k in range(n))
        assert res["last"][-1] == pytest.approx(exact, abs=1e-8)


def test_an_evaluate_true_parameter_is_structural():
    m = api.load(MODELS, model="Fixed")
    assert m.meta()["structural"] == ["k"]
    res = m.simulate(params={"k": 3.0, "c": 2.0}, progress=False)
    assert res["y"][-1] == pytest.approx(5.0, abs=1e-9)


def test_a_size_that_is_not_an_integer_is_an_error():
    with pytest.raises(PshevError, match="Integer"):
        run("Chain", params={"n": 2.5})


def pshev(*args):
    return subprocess.run([sys.executable, "-m", "pshev_dsl", *args], capture_output=True,
                          text=True)


def test_cli_param_false_removes_the_damper(tmp_path):
    out = tmp_path / "o.csv"
    r = pshev("simulate", MODELS, "--model", "Damped", "--param", "useDamper=false",
              "--out", str(out), "--method", "DOP853")
    assert r.returncode == 0, r.stderr
    res = read_csv(out)
    assert "tau_d" not in res and res["w"][-1] == pytest.approx(1.0, abs=1e-12)
    r = pshev("simulate", MODELS, "--model", "Damped", "--param", "useDamper=maybe")
    assert r.returncode == 2 and "not a number, true or false" in r.stderr


@pytest.mark.parametrize("model, params, var", [("Chain", {"n": 4}, "last"),
                                                ("Damped", {"useDamper": False}, "w")])
def test_rumoca_compiled_for_the_value_gives_the_same(model, params, var):
    rm = pytest.importorskip("rumoca", reason="rumoca is not installed (pip install rumoca)")
    # rumoca refuses a structural override at simulation ("change it by recompiling"):
    # give it the value as a modifier of a wrapper class instead
    mods = ", ".join(f"{k} = {str(v).lower()}" for k, v in params.items())
    src = open(MODELS).read() + f"\nmodel Variant\n  extends {model}({mods});\nend Variant;\n"
    res = run(model, params=params, interval=0.05)
    r = rm.Session().loads(src, model="Variant").simulate(
        t=(0.0, 1.0), dt=0.05, config=rm.SimConfig(rtol=1e-11, atol=1e-11))
    import numpy as np
    ref = np.interp(res.time, np.asarray(r.time), np.asarray(r[var]))
    assert np.max(np.abs(res[var] - ref)) < 1e-6
