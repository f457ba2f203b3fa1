"""Every bundled model (models/, examples/) is Modelica another tool can read: no call of a
built-in that only pshev has. The pshev-only built-ins are the compiler's own list
(compiler.flatten.expressions.pshev_only_builtins: the names its evaluator takes as built-ins
less Modelica's). The look-ups that were on the `interpolate` built-in give the values of an
independent interpolation (numpy.interp)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from compiler.flatten import builtins as bi
from compiler.flatten.expressions import builtin_names, pshev_only_builtins
from helpers import PROJECT_ROOT
from pshev_dsl import ast
from pshev_dsl.parser import parse_file, parse_text


def _walk(node, scopes, found):
    """Collect (name, span) of each call of a pshev-only built-in under `node`; `scopes` are
    the enclosing classes, whose own elements shadow a built-in (Tables.Internal.interpolate)."""
    if isinstance(node, ast.ClassDef):
        scopes = scopes + (node,)
    if isinstance(node, ast.Call) and not node.func.global_ and len(node.func.parts) == 1:
        name = node.func.parts[0].name
        if name in pshev_only_builtins() and not any(c.element_named(name) for c in scopes):
            found.append((name, node.span))
    if dataclasses.is_dataclass(node):
        for f in dataclasses.fields(node):
            _walk(getattr(node, f.name), scopes, found)
    elif isinstance(node, (tuple, list)):
        for x in node:
            _walk(x, scopes, found)


def pshev_only_calls(tree) -> list:
    found: list = []
    _walk(tree, (), found)
    return found


def test_the_compilers_list_splits_its_builtins_into_modelica_and_pshev_only():
    names = builtin_names()
    assert {"der", "pre", "sin", "cat", "Clock", "interpolate"} <= names
    assert pshev_only_builtins() == names - bi.MODELICA_BUILTINS
    assert "interpolate" in pshev_only_builtins() and "der" not in pshev_only_builtins()


def test_detector_finds_a_builtin_call_and_not_a_function_of_that_name():
    bad = parse_text("model M Real y; parameter Real t[2, 2] = [0, 0; 1, 1];\n"
                     "equation y = interpolate(t, time); end M;")
    assert [n for n, _ in pshev_only_calls(bad)] == ["interpolate"]
    assert pshev_only_calls(bad)[0][1].line == 2
    good = parse_text("package P function interpolate input Real x; output Real y; algorithm "
                      "y := x; end interpolate; model M Real y = interpolate(time); "
                      "Real z = Modelica.Math.Vectors.interpolate({0, 1}, {0, 1}, time); "
                      "end M; end P;")
    assert pshev_only_calls(good) == []


def test_no_bundled_model_calls_a_pshev_only_builtin():
    files = [f for d in ("models", "examples") for ext in ("*.pshev", "*.mo")
             for f in sorted((PROJECT_ROOT / d).rglob(ext))]
    assert len(files) > 60
    offenders = [f"{f.relative_to(PROJECT_ROOT)}:{s.line}: {n}" for f in files
                 for n, s in pshev_only_calls(parse_file(f))]
    assert offenders == []


@pytest.mark.parametrize("motor", ["MG1", "MG2"])
def test_plant_mt_torque_commands_match_numpy_interp(motor):
    from pshev_dsl import api

    # the tables of examples/plant_mt.pshev (time, torque), interpolated by numpy
    res = api.load(str(PROJECT_ROOT / "examples" / "plant_mt.pshev")).simulate(
        stop=3.0, interval=0.01, progress=False)
    rows = {"MG1": [[0, 0], [1.0, 0], [1.3, 9.7], [1.5, 9.7], [1.6, 69.7], [2.25, 69.7],
                    [2.35, -22.1], [6, -22.1]],
            "MG2": [[0, 17.1], [1.0, 17.1], [1.3, 30.3], [1.5, 30.3], [1.6, 111.7],
                    [2.25, 111.7], [2.35, -12.9], [6, -12.9]]}[motor]
    want = np.interp(res["time"], *np.array(rows).T)
    assert np.max(np.abs(res[f"plant.tau{motor}_ref"] - want)) < 1e-12 * 111.7
