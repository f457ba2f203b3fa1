"""Events that once gave a silent wrong answer (issue 12, "Numbers"), against analytic
references: a reinit in a when-clause that changes its own condition, Zeno accumulation, a
relation true only inside one integrator step."""
from __future__ import annotations

import math

import numpy as np
import pytest

from helpers import model_path
from pshev_dsl import api
from pshev_dsl.diagnostics import SimulationError

MODELS = model_path("numbers.pshev")
ALL_METHODS = ["DOPRI5", "RK45", "LSODA", "Radau", "BDF"]


def simulate(name, **options):
    return api.load(MODELS, model=f"Numbers.{name}").simulate(progress=False, **options)


def sawtooth(t):
    """V of Numbers.Sawtooth: V = t - T_k after the k-th reset, T_k = 0.25 k (k + 1) / 2."""
    k = np.floor((np.sqrt(1 + 32 * np.asarray(t)) - 1) / 2)  # resets by time t
    return t - 0.125 * k * (k + 1)


@pytest.mark.parametrize("method", ALL_METHODS)
def test_a_reinit_in_a_clause_that_changes_its_own_condition_is_applied(method):
    res = simulate("Sawtooth", stop=4.0, interval=0.01, method=method, tolerance=1e-8)
    resets = 0.125 * np.arange(1, 6) * np.arange(2, 7)  # 0.25, 0.75, 1.5, 2.5, 3.75
    away = np.min(np.abs(res.time[:, None] - resets[None, :]), axis=1) > 1e-6
    err = np.abs(res["V"] - sawtooth(res.time))[away]
    assert err.max() < 1e-6, err.max()
    assert res["Vmax"][-1] == pytest.approx(0.25 * 6)
    assert res.stats.state_events == 5


@pytest.mark.parametrize("method", ALL_METHODS + ["RK23", "DOP853"])
def test_a_relation_true_only_inside_one_step_is_seen(method):
    """sin(time) > 0.99 holds for 0.28 s around pi/2 and 5 pi/2; with Interval = 1 s every
    method's steps are longer than that, and before the interior checks LSODA, RK23 and
    DOP853 saw no pulse, the others only one."""
    res = simulate("Pulse", method=method)
    assert res["n"][-1] == 2
    assert abs(res["t_on"][-1] - (2 * math.pi + math.asin(0.99))) < 1e-6


@pytest.mark.parametrize("method", ALL_METHODS)
def test_zeno_stops_with_the_time_and_the_relation(method):
    """The ball's impacts accumulate at t1 (1 + 2 e / (1 - e)), t1 = sqrt(2 / 9.81); it used
    to fall through the floor there (h = -29.8 at t = 5) and exit 0."""
    t_zeno = math.sqrt(2 / 9.81) * (1 + 2 * 0.7 / 0.3)
    with pytest.raises(SimulationError, match=r"Zeno.*h <= 0 \(.*numbers.pshev") as err:
        simulate("Ball", method=method)
    limit = float(str(err.value).split("towards time ")[1].split(";")[0])
    assert abs(limit - t_zeno) < 2e-3, limit - t_zeno
    at = float(str(err.value).split("at time ")[1].split(":")[0])
    assert t_zeno - 0.05 < at < t_zeno


@pytest.mark.parametrize("method", ["DOPRI5", "LSODA"])
@pytest.mark.parametrize("events", ["c", "python"])
def test_a_sliding_mode_stops_with_the_relation_at_once(method, events, monkeypatch):
    """x' = -1 above 0, +1 below: x reaches 0 at t = 1 and the switch flips at every step
    the integrator takes there. Before, the run went on through 100 000 events of ~1e-12 s
    (25 s of CPU) and stopped with a list of every relation; now it stops at the twelfth
    crossing in one direction, at t = 1, naming the relation; x is exact up to there."""
    monkeypatch.setenv("PSHEV_EVENTS", events)
    with pytest.raises(SimulationError, match=r"chattering \(a sliding mode\) at time 1: the "
                                              r"relation x > 0 \(.*numbers.pshev:\d+:\d+\)"):
        simulate("Sliding", method=method)


def test_the_chattering_rule_of_the_c_event_loop_is_the_python_one():
    """hybrid.c's CHATTER and ZENO_WINDOW are events.py's (the C loop hands the event to
    Python, which must see the same sliding mode)."""
    import re
    from pathlib import Path

    from compiler.runtime import events

    text = (Path(events.__file__).parent / "c" / "hybrid.c").read_text()
    assert float(re.search(r"#define CHATTER (\S+)", text).group(1)) == events.CHATTER
    assert int(re.search(r"#define ZENO_WINDOW (\d+)", text).group(1)) == events.ZENO_WINDOW
    assert events.chattering([1.0 + 1e-12 * i for i in range(events.ZENO_WINDOW + 2)])
    assert not events.chattering([1.0 + 1e-12 * i for i in range(events.ZENO_WINDOW + 1)])
    assert not events.chattering([1.0 + 1e-6 * i for i in range(events.ZENO_WINDOW + 2)])


def test_a_ball_that_comes_to_rest_is_not_zeno():
    """The same impacts over a run that ends before they accumulate: no error; the bounce
    times are the analytic ones."""
    res = simulate("Ball", stop=2.45, method="DOPRI5", tolerance=1e-8)
    assert res.stats.state_events == 18  # 9 impacts, each h <= 0 turning true, then false
    np.testing.assert_allclose(res["h"], ball_height(res.time), atol=1e-6)


def ball_height(t, e=0.7, g=9.81):
    """The analytic height of Numbers.Ball: a fall from 1 m, then flights of speed e^k v1."""
    v1 = math.sqrt(2 * g)
    impacts = [v1 / g]
    for k in range(1, 40):
        impacts.append(impacts[-1] + 2 * e ** k * v1 / g)
    t = np.asarray(t, dtype=float)
    k = np.searchsorted(impacts, t)  # flights completed
    start = np.where(k == 0, 0.0, np.take(impacts, np.maximum(k - 1, 0)))
    v0 = np.where(k == 0, 0.0, e ** k * v1)
    h0 = np.where(k == 0, 1.0, 0.0)
    tau = t - start
    return h0 + v0 * tau - 0.5 * g * tau ** 2
