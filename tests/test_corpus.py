"""The corpus of small models written as Modelica users write them (tests/corpus/*.mo, one per
feature of issue 13): each against its analytic answer (or an independent scipy
computation), and the same file, unchanged, in rumoca wherever rumoca supports the feature
(results within 1e-6 of each other; otherwise skipped with the reason rumoca gives)."""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from lever_corpus import LEVERS, reference as lever_reference
from pshev_dsl import api

CORPUS = Path(__file__).resolve().parent / "corpus"
e, sin, cos, sqrt = np.exp, np.sin, np.cos, np.sqrt


@dataclass
class Case:
    stop: float
    expect: dict  # variable -> f(t) (numpy)
    tol: float = 1e-7
    interval: float = 0.01
    rumoca: str = ""  # why rumoca cannot run it ('' when it can)
    events: tuple = ()  # times of discontinuities: points within 1e-6 of them are skipped
    slow: bool = False
    rumoca_tol: float = 1e-11  # rumoca's rtol and atol


def _homotopy_root():
    from scipy.optimize import brentq
    return brentq(lambda y: y * y + 1 - 200 * math.exp(-(y - 10) ** 2), 8.5, 9.5, xtol=1e-15)


def _pendulum(t):
    from scipy.integrate import solve_ivp
    th0 = math.asin(0.1)
    sol = solve_ivp(lambda _, s: [s[1], -9.81 * math.sin(s[0])], (0, t[-1]), [th0, 0.0],
                    t_eval=t, rtol=1e-12, atol=1e-12, method="DOP853")
    return sol.y[0]


def _semilinear_integral(t):
    from scipy.integrate import quad
    f = lambda s: (2 if math.sin(2 * s) >= 0 else 0.5) * math.sin(2 * s)
    return np.array([quad(f, 0, x, points=[math.pi / 2, math.pi], epsabs=1e-13)[0] for x in t])


def _delay_steps(t):  # x' = -x(t - 1), x = 1 before 0: method of steps
    return np.where(t <= 1, 1 - t, t ** 2 / 2 - 2 * t + 1.5)


def _expm_identity(t):
    from scipy.linalg import expm
    A = np.array([[0.0, 1.0], [-1.0, 0.0]]) - 2 * np.eye(2)
    return np.array([expm(A * s) @ [1.0, 0.0] for s in t])


def _clamped(t):
    v = np.stack([sin(3 * t), 0.5 * t, -t])
    return np.clip(v, -0.6, 0.6).sum(axis=0)


def _first_above(t):
    v = np.stack([t, 2 * t, 3 * t])
    above = v > 1.2
    return np.where(above.any(axis=0), above.argmax(axis=0) + 1, 0).astype(float)


def _bounce(t):
    g, t1 = 9.81, math.sqrt(2 / 9.81)
    up = 0.5 * g * t1
    return np.where(t <= t1, 1 - g / 2 * t ** 2, up * (t - t1) - g / 2 * (t - t1) ** 2)


def _triangle(t):  # the relay: up at 1 to 0.8, down to 0.2, up to 0.8, ...
    out = []
    for s in t:
        if s <= 0.8:
            out.append(s)
            continue
        k, r = divmod(s - 0.8, 0.6)
        out.append(0.8 - r if k % 2 == 0 else 0.2 + r)
    return np.array(out)


def _edges(t):
    k = np.floor(t)
    frac = t - k
    rises = k + (frac >= 1 / 12)
    falls = k + (frac >= 5 / 12)
    return rises, rises + falls


def _init_discrete(t):
    """count from 3 (integer(3.7)), +1 at 0.25, 0.75, 1.25; T0 from 0.25, +1 when count > 5
    (at 1.25); x' = count + T0."""
    edges = np.array([0.0, 0.25, 0.75, 1.25])
    rates = np.array([3.25, 4.25, 5.25, 7.25])
    count = 3 + np.searchsorted(edges[1:], t, side="right")
    k = np.searchsorted(edges, t, side="right") - 1
    base = np.concatenate([[0.0], np.cumsum(np.diff(edges) * rates[:-1])])
    return count.astype(float), base[k] + rates[k] * (t - edges[k])


W1 = lambda t: e(-0.2 * t / 1.75)
ZETA = 0.1
WD = math.sqrt(4 - ZETA ** 2)
T1 = math.sqrt(2 / 9.81)
T_BELOW_1 = math.log(2.6) / 5  # InitFixedFalseDiscrete: x = 2.6 exp(-5 t) reaches 1

CASES = {
    "InitStartNoFixed": Case(1, {"w": lambda t: 2 * e(-t)}),
    "InitSteadyState": Case(1, {"x": lambda t: 1.5 + 0 * t, "y": lambda t: 1.5 - 0.5 * e(-t)}),
    "InitOverdetermined": Case(1, {"w1": W1, "w2": lambda t: W1(t) / 2}),
    "InitNonlinear": Case(1, {"x": lambda t: 2 * e(-t)}),
    "InitDiscrete": Case(1.6, {"count": lambda t: _init_discrete(t)[0],
                               "x": lambda t: _init_discrete(t)[1]},
                         events=(0.25, 0.75, 1.25),
                         rumoca="rumoca 0.10 does not fire 'when count > 5' when count "
                                "changes at another event (its T0 stays 0.25; the event "
                                "iteration of Modelica sets it to 1.25 at t = 1.25)"),
    "InitAlgorithm": Case(1.2, {"x": lambda t: np.where(t <= math.log(2), e(-t),
                                                        0.5 * e(-2 * (t - math.log(2))))},
                          events=(math.log(2),), tol=1e-6),
    "InitFixedFalseParameters": Case(1, {"x": lambda t: 2.6 * e(-5 * t),
                                         "y": lambda t: 5 * 2.6 * e(-5 * t)}),
    "InitFixedFalseDiscrete": Case(1, {"k": lambda t: np.where(t < T_BELOW_1, 5.0, 4.0),
                                       "T0": lambda t: np.where(t < T_BELOW_1, 2.5, T_BELOW_1),
                                       "x": lambda t: np.where(t < T_BELOW_1, 2.6 * e(-5 * t),
                                                               e(-(t - T_BELOW_1)))},
                                   events=(T_BELOW_1,), tol=1e-7,
                                   rumoca="rumoca 0.10 refuses discrete initial unknowns ('a "
                                          "discrete-time coordinate or its `pre`')"),
    "EnumCompare": Case(1, {"x": lambda t: e(-2 * t), "ratio": lambda t: 2 + 0 * t}),
    "EnumOrdinal": Case(1, {"x": lambda t: 13 * t}),
    "EnumArray": Case(1, {f"p[{i}]": (lambda t, i=i: e(-i * t)) for i in (1, 2, 3)},
                      rumoca="rumoca 0.10 refuses 'for a in Axis' ('Axis' is a class)"),
    "InnerOuter": Case(1, {"a.v": lambda t: -9.81 * t, "b.v": lambda t: -9.81 * t}),
    "InnerOuterModel": Case(1, {"env.T": lambda t: 290 + 10 * e(-0.1 * t),
                                "p1.reading": lambda t: 16.85 + 10 * e(-0.1 * t),
                                "p2.reading": lambda t: 16.85 + 10 * e(-0.1 * t)}),
    "TupleEquation": Case(1, {"x": lambda t: 2 * cos(t), "y": lambda t: 2 * sin(t),
                              "s": lambda t: 2 * sin(t)}),
    "FunctionFor": Case(1, {"y": lambda t: sum(t ** k / math.factorial(k) for k in range(13))}),
    "FunctionArrayIf": Case(1, {"y": _clamped}, events=(math.asin(0.6) / 3, 0.6)),
    "FunctionWhile": Case(1, {"q": lambda t: (2 - t / 2) ** 2}, tol=1e-7,
                          rumoca="rumoca 0.10 refuses the while-loop ('a statement without "
                                 "a checked DAE owner')"),
    "FunctionBreak": Case(1, {"k": _first_above}, events=(0.4, 0.6, 1.2),
                          rumoca="rumoca 0.10 refuses the loop with break ('does not have "
                                 "a proved finite arithmetic-series form')"),
    "FunctionDefaults": Case(1, {"x": lambda t: 0.5 + 0.5 * cos(math.sqrt(104) * t)}),
    "Delay": Case(2, {"x": _delay_steps}, tol=1e-7),
    "DelaySine": Case(2, {"y": lambda t: sin(np.maximum(t - 0.5, 0)),
                          "z": lambda t: np.where(t < 0.5, 0, 1 - cos(t - 0.5))}, tol=1e-7,
                      rumoca="rumoca 0.10's delay of sin(time) is off by 2.2e-4 against "
                             "the analytic sin(t - 0.5) (pshev: 9e-10), beyond the 1e-6 "
                             "the comparison allows"),
    "DelayVariable": Case(2, {"y": lambda t: np.maximum(t - 0.5 - 0.25 * sin(t), 0)},
                          tol=1e-7),
    "Homotopy": Case(1, {"y": lambda t: _homotopy_root() + 0 * t,
                         "x": lambda t: _homotopy_root() * t}, tol=1e-7),
    "SemiLinear": Case(2, {"y": lambda t: np.where(sin(2 * t) >= 0, 2, 0.5) * sin(2 * t),
                           "z": _semilinear_integral}, tol=1e-6),
    "SemiLinearChain": Case(4, {"y": lambda t: np.where(sin(t) >= 0, 2, 5) * sin(t),
                                "s1": lambda t: np.where(sin(t) >= 0, 2.0, 5.0),
                                "z": lambda t: np.where(t <= math.pi, 2 * (1 - cos(t)),
                                                        4 + 5 * (-1 - cos(t)))},
                            events=(math.pi,), tol=1e-6),
    "SemiLinearZeroFlow": Case(1, {"sb": lambda t: 2 + 0 * t, "y": lambda t: 0 * t}),
    "Cross": Case(1, {"r[1]": lambda t: cos(2 * t), "r[2]": lambda t: sin(2 * t),
                      "r[3]": lambda t: 0 * t}),
    "Skew": Case(1, {"r[1]": lambda t: cos(1.5 * t), "r[2]": lambda t: 0 * t,
                     "r[3]": lambda t: -sin(1.5 * t)},
                 rumoca="rumoca 0.10 has no skew() ('unsupported runtime operator')"),
    "Identity": Case(1, {"x[1]": lambda t: _expm_identity(t)[:, 0],
                         "x[2]": lambda t: _expm_identity(t)[:, 1]}),
    "Diagonal": Case(1, {f"x[{i}]": (lambda t, i=i: e(-i * t)) for i in (1, 2, 3)}),
    "FillZerosOnes": Case(1, {"x[2]": lambda t: 2 * e(-t), "z[3]": lambda t: t + 2 * e(-t)}),
    "Linspace": Case(1, {f"x[{i}]": (lambda t, i=i: e(-(1 + 0.5 * (i - 1)) * t))
                         for i in range(1, 6)}),
    "Cat": Case(1, {"b[1]": lambda t: t, "b[3]": lambda t: 2 * t, "M[1,1]": lambda t: t,
                    "M[2,1]": lambda t: 1 + 0 * t, "M[1,3]": lambda t: 3 + 0 * t,
                    "M[2,3]": lambda t: 5 * t}),
    "Ndims": Case(1, {"x": lambda t: 5 * t},
                  rumoca="rumoca 0.10 has no ndims() ('unsupported runtime operator')"),
    "ScalarVectorMatrix": Case(1, {"s": lambda t: 2 * t, "v[1]": lambda t: t,
                                   "v[3]": lambda t: 3 + 0 * t, "M[2,1]": lambda t: t},
                               rumoca="rumoca 0.10 has no scalar() ('unsupported runtime "
                                      "operator')"),
    "Product": Case(1, {"p": lambda t: 6 * (1 + t), "s": lambda t: 6 + t}),
    "MatrixAlgebra": Case(1, {"x[1]": lambda t: cos(2 * t), "x[2]": lambda t: sin(2 * t)}),
    "MinMax": Case(2, {"a": lambda t: np.minimum(sin(t), 0.5),
                       "b": lambda t: np.maximum(np.maximum(t, 0.3), 1 - t)}),
    "StringMessage": Case(1.5, {"x": lambda t: t}),
    "WhenSample": Case(1.2, {"n": lambda t: np.floor(t / 0.25 + 1e-9) + 1,
                             "hold": lambda t: sin(np.floor(t / 0.25 + 1e-9) * 0.25)},
                       events=(0.25, 0.5, 0.75, 1.0)),
    "Reinit": Case(0.85, {"h": _bounce}, events=(T1,), tol=1e-6),
    "IfEquation": Case(1, {"x": lambda t: np.where(t <= 0.5, t, 0.5 * e(-2 * (t - 0.5)))},
                       events=(0.5,)),
    "EdgeChange": Case(2, {"rises": lambda t: _edges(t)[0], "changes": lambda t: _edges(t)[1]},
                       events=(1 / 12, 5 / 12, 13 / 12, 17 / 12)),
    "NoEventSmooth": Case(1, {"y": lambda t: np.maximum(t - 0.5, 0) + (t - 0.25) ** 2,
                              "z": lambda t: np.maximum(t - 0.5, 0) ** 2 / 2
                              + ((t - 0.25) ** 3 + 0.25 ** 3) / 3}, tol=1e-6),
    "IntegerOps": Case(1, {"x": lambda t: -5.5 * t}),
    "IntegerEvents": Case(0.9, {"k": lambda t: np.floor(3 * t + 1e-12),
                                "y": lambda t: np.where(t < 1 / 3, 0, np.where(
                                    t < 2 / 3, t - 1 / 3, 1 / 3 + 2 * (t - 2 / 3)))},
                          events=(1 / 3, 2 / 3)),
    "RecordParameter": Case(1, {"w": lambda t: 3 * e(-0.25 * t)}),
    "ExtendsModifiers": Case(1, {"f.x": lambda t: e(-4 * t), "s.x": lambda t: e(-0.5 * t)}),
    "ConnectFlange": Case(1, {"i1.phi": lambda t: 0.5 + 0.5 * cos(math.sqrt(8) * t),
                              "i2.phi": lambda t: 0.5 - 0.5 * cos(math.sqrt(8) * t)}),
    "AlgorithmSection": Case(2, {"y": lambda t: np.clip(2 * sin(t), -1, 1)},
                             rumoca="rumoca 0.10 refuses a read of y after its assignment "
                                    "in a model algorithm ('requires an SSA event "
                                    "transition')"),
    "DerExpression": Case(1, {"x": lambda t: e(-t), "y": lambda t: e(-2 * t),
                              "z": lambda t: -e(-2 * t)}),
    "ConditionalComponent": Case(1, {"w": lambda t: e(-2 * t)}),
    "Comprehension": Case(1, {"x[3]": lambda t: e(-9 * t),
                              "total": lambda t: sum(e(-i * i * t) for i in range(1, 5))}),
    "ForEquation": Case(1, {"x[1]": lambda t: t, "x[2]": lambda t: t ** 2 / 2,
                            "x[3]": lambda t: t ** 3 / 6}),
    "Pendulum": Case(1, {"x": lambda t: sin(_pendulum(t)), "y": lambda t: -cos(_pendulum(t))},
                     tol=1e-6),
    "Hysteresis": Case(2.5, {"x": _triangle}, events=(0.8, 1.4, 2.0), tol=1e-6),
    "ExternalC": Case(1, {"x": lambda t: t + t ** 2 + t ** 3},
                      rumoca="rumoca 0.10 does not run external C functions ('calls "
                             "`corpus_poly`, which this runtime cannot execute')"),
    "ParameterBinding": Case(1, {"x": lambda t: e(-ZETA * t) * (cos(WD * t)
                                                                + ZETA / WD * sin(WD * t))}),
}

# The lever drivetrains of Levers.mo (one package, its models the cases): index 3, start values
# on some speeds and no fixed; against the reduced lever ODE (tests/lever_corpus.py). The
# output grid avoids the PI's ticks, where the held output jumps.
RUMOCA_STARTS = ("rumoca 0.10 starts {} at its default start 0 (its selected state) and "
                 "discards the given start of {}; with a start on every lever node it agrees "
                 "(the other lever models)")
LEVER_CASES = {
    "PlanetaryStartsOnTwo": dict(rumoca=RUMOCA_STARTS.format("sun.w", "carrier.w")),
    # rumoca 0.10 stops at rtol 1e-11 ("accepted-interval left endpoint sampler state 1 is
    # 7.864370460791128, but the checked point carries 7.864370460939324")
    "PlanetarySampledPI": dict(interval=0.005, events=tuple(np.arange(0, 101) * 0.01),
                               rumoca_tol=1e-10),
    "RavigneauxBrakePI": dict(interval=0.005, events=tuple(np.arange(0, 51) * 0.02)),
}
for _name, _lever in LEVERS.items():
    _vars = [f"{n}.w" for n in _lever.nodes if n != "housing"] + \
        [f"{n}.phi" for n in _lever.nodes if n != "housing"] + (["pi.y"] if _lever.pi else [])
    CASES[f"Levers.{_name}"] = Case(_lever.stop, {v: lever_reference(_name, v) for v in _vars},
                                    tol=1e-6, **LEVER_CASES.get(_name, {}))


@functools.lru_cache(maxsize=None)
def _run(name: str):
    case = CASES[name]
    m = api.load(str(CORPUS / f"{name.split('.')[0]}.mo"), model=name)
    return m.simulate(stop=case.stop, interval=case.interval, tolerance=1e-10,
                      progress=False)


def run_pshev(name: str, case: Case):
    return _run(name)


def _away_from_events(t, events):
    keep = np.ones(len(t), dtype=bool)
    for te in events:
        keep &= np.abs(t - te) > 1e-6
    return keep


def _params():
    return [pytest.param(n, marks=pytest.mark.slow) if CASES[n].slow else n for n in CASES]


def test_the_corpus_is_complete():
    files = sorted(p.stem for p in CORPUS.glob("*.mo"))
    assert files == sorted({n.split(".")[0] for n in CASES}) and len(files) >= 40
    levers = [n for n in CASES if n.startswith("Levers.")]
    text = (CORPUS / "Levers.mo").read_text()
    assert len(levers) >= 8 and "fixed =" not in text and all(
        f"model {n.split('.')[1]} " in text for n in levers)


@pytest.mark.parametrize("name", _params())
def test_pshev_gives_the_expected_numbers(name):
    case = CASES[name]
    res = run_pshev(name, case)
    t = np.asarray(res.time)
    keep = _away_from_events(t, case.events)
    for var, f in case.expect.items():
        want = np.broadcast_to(np.asarray(f(t), dtype=float), t.shape)
        err = np.max(np.abs(np.asarray(res[var])[keep] - want[keep]))
        assert err <= case.tol, f"{name}: {var} is off by {err:.3g} (tolerance {case.tol:g})"


def run_rumoca(name: str, case: Case, times):
    rm = pytest.importorskip("rumoca", reason="rumoca is not installed (pip install rumoca)")
    if case.rumoca:
        pytest.skip(case.rumoca)
    r = rm.Session().loads((CORPUS / f"{name.split('.')[0]}.mo").read_text(),
                           model=name).simulate(
        t=(0.0, case.stop), dt=case.interval,
        config=rm.SimConfig(rtol=case.rumoca_tol, atol=case.rumoca_tol))
    return {n: (np.asarray(r.time), np.asarray(r[n])) for n in r.names}


@pytest.mark.parametrize("name", _params())
def test_rumoca_gives_the_same(name):
    case = CASES[name]
    res = run_pshev(name, case)
    ref = run_rumoca(name, case, res.time)
    t = np.asarray(res.time)
    shared = [n for n in ref if n in res.names and not n.startswith(("$", "der("))]
    assert set(case.expect) <= set(shared), f"{name}: rumoca lacks {set(case.expect) - set(shared)}"
    keep = _away_from_events(t, case.events + tuple(_switches(ref, t)))
    for n in shared:
        rt, rv = ref[n]
        other = np.interp(t, rt, rv)
        err = np.max(np.abs(np.asarray(res[n])[keep] - other[keep]))
        assert err <= 1e-6, f"{name}: {n} differs from rumoca by {err:.3g}"


def _switches(ref, t):
    """Output times next to a jump of a rumoca signal (its time grid may hold both sides)."""
    out = []
    for rt, rv in ref.values():
        same = np.flatnonzero(np.diff(rt) == 0)
        out += [float(rt[i]) for i in same]
    return out
