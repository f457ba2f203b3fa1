"""Hybrid semantics on small models (tests/models/events.pshev): state events with reinit,
when-clauses (edges, elsewhen, a condition already true at the start, initial()), edge/change/pre,
assert and terminate, the event-iteration error, sample clocks, and the result's discrete columns
and event points. Expected values are analytic."""
from __future__ import annotations

import math

import numpy as np
import pytest

from helpers import bounce_times, model_path, read_csv
from pshev_dsl.diagnostics import SimulationError

MODELS = model_path("events.pshev")


def simulate(name, **options):
    from pshev_dsl import api

    return api.load(MODELS, model=name).simulate(progress=False, **options)


def changes(res, name):
    """(time, new value) at each change of a recorded variable."""
    v = res[name]
    i = np.flatnonzero(np.diff(v) != 0) + 1
    return list(zip(res.time[i].tolist(), v[i].tolist()))


def test_bouncing_ball_bounce_times_match_the_analytic_ones():
    res = simulate("BouncingBall", tolerance=1e-8, event_points=True)
    expected = bounce_times(n=4)  # t4 = 2.21 s < StopTime 2.5
    found = np.array([t for t, _ in changes(res, "bounces")])
    assert len(found) == 4 and res["bounces"][-1] == 4
    assert np.max(np.abs(found - expected)) < 1e-6, found - expected
    assert abs(res["t_last"][-1] - expected[-1]) < 1e-6
    # the velocity jumps from -v to +e*v at each bounce (event points: before and after)
    k = np.flatnonzero(np.isclose(res.time, expected[0], atol=1e-6))
    v_before, v_after = res["v"][k[0]], res["v"][k[-1]]
    assert v_before == pytest.approx(-9.81 * expected[0], rel=1e-6)
    assert v_after == pytest.approx(-0.8 * v_before, rel=1e-9)


def test_when_condition_true_at_start_does_not_fire_but_initial_does():
    res = simulate("TrueAtStart")
    assert res["fired"][0] == 0 and res["initialFired"][0] == 1
    # x = cos(2 pi t) > 0.5 again from t = 5/6: the only firing
    assert changes(res, "fired") == [(pytest.approx(5 / 6, abs=res.time[1]), 1.0)]
    assert res["t_fired"][-1] == pytest.approx(5 / 6, abs=1e-5)
    assert res["initialFired"][-1] == 1


def test_edge_change_and_pre_count_the_sign_changes_of_a_sine():
    res = simulate("EdgeCounter")
    zero = lambda k: (k * math.pi - 0.3) / (2 * math.pi)  # zeros of sin(2 pi t + 0.3)
    assert res["rising"][-1] == 2 and res["falls"][-1] == 2 and res["toggles"][-1] == 4
    assert res["t_rise"][-1] == pytest.approx(zero(4), abs=1e-9)
    assert [t for t, _ in changes(res, "toggles")] == pytest.approx([zero(k) for k in (1, 2, 3, 4)],
                                                                    abs=res.time[1])
    assert abs(res["x_at_fall"][-1]) < 1e-9  # pre(x) at the falling zero crossing
    # wasUp = pre(up): equal to up between events
    assert np.array_equal(res["wasUp"], res["up"])


def test_elsewhen_takes_the_first_branch_that_becomes_true():
    res = simulate("Elsewhen", tolerance=1e-9)
    assert [(round(t, 6), v) for t, v in changes(res, "branch")] == \
        [(0.252, 1.0), (0.502, 2.0), (0.752, 3.0)]  # output points after 0.25, 0.5, 0.75


def test_chattering_model_ends_with_the_event_iteration_error():
    with pytest.raises(SimulationError) as info:
        simulate("Chattering")
    text = str(info.value)
    assert "event iteration did not settle at time 0.5" in text and "b" in text.split(":")[-1]


def test_assert_failure_stops_with_time_and_message():
    with pytest.raises(SimulationError) as info:
        simulate("AssertFails")
    assert "assertion failed at time 0.75" in str(info.value)
    assert "h dropped below 0.25" in str(info.value)


def test_terminate_ends_the_result_at_its_event():
    res = simulate("Terminates", tolerance=1e-10)
    t_hit = math.sqrt(2 / 9.81)
    assert res.time[-1] == pytest.approx(t_hit, abs=1e-9)
    assert abs(res["h"][-1]) < 1e-9 and np.all(np.diff(res.time) > 0)


def test_sample_clock_fires_at_exact_times_and_holds_between():
    res = simulate("Clock", interval=0.005)
    T = 0.01
    assert res["ticks"][-1] == 91  # 0.1, 0.11, ..., 1.0 (the stop time is an event)
    assert res.stats.time_events == 91
    tick_times = [v for _, v in changes(res, "t_tick")]  # t_tick = time at each tick
    assert tick_times == pytest.approx([0.1 + k * T for k in range(91)], abs=1e-12)
    assert res["doubled"][-1] == 2 ** 10  # the algorithm's entry value is pre(doubled)
    # held = 0.5 from t = 0.1 on: x = t before, 0.1 + 1.5 (t - 0.1) after
    assert res["x"][-1] == pytest.approx(0.1 + 1.5 * 0.9, rel=1e-9)
    # samples continue the integrator rather than restarting it
    assert res.stats.steps < 400


def test_csv_has_discrete_columns_as_0_1_and_optional_event_points(tmp_path):
    res = simulate("EdgeCounter", event_points=True)
    path = tmp_path / "edges.csv"
    res.to_csv(path)
    data = read_csv(path)
    assert set(np.unique(data["up"])) == {0.0, 1.0}
    t_fall = (math.pi - 0.3) / (2 * math.pi)
    rows = np.flatnonzero(np.abs(data["time"] - t_fall) < 1e-9)
    assert len(rows) == 2  # before and after the event, at the same time
    assert (data["up"][rows[0]], data["up"][rows[1]]) == (1.0, 0.0)
    assert (data["falls"][rows[0]], data["falls"][rows[1]]) == (0.0, 1.0)
    plain = simulate("EdgeCounter")
    assert len(plain.time) == len(res.time) - 8  # four events, two rows each


def test_reinit_of_a_non_state_is_refused_with_its_name():
    from pshev_dsl import api
    from pshev_dsl.diagnostics import PshevError

    with pytest.raises(PshevError) as info:
        api.load(MODELS, model="ReinitAlgebraic").compiled(use_cache=False)
    assert "reinit(y" in str(info.value) and "not a state" in str(info.value)


def test_model_without_states_runs_its_clock():
    res = simulate("SampledCounterNoStates", interval=0.125)
    assert res["n"].tolist() == [1, 1, 2, 2, 3, 3, 4, 4, 5]  # samples at 0, 0.25, ..., 1
    assert res["odd"].tolist() == [1, 1, 0, 0, 1, 1, 0, 0, 1]


def test_when_terminal_acts_at_the_stop_time():
    res = simulate("Clock", interval=0.1)
    assert res["atEnd"][-1] == 1 and np.all(res["atEnd"][:-1] == 0)


ALGORITHM_SWAP = """
model AlgorithmSwap "b := a; a := 5 in a when-algorithm: b takes a's value at entry (pre)"
  discrete Real a(start = 1, fixed = true);
  discrete Real b(start = 0, fixed = true);
  discrete Real c(start = 0, fixed = true);
algorithm
  when time >= 0.5 then
    b := a;
    a := 5;
    c := a + 1;
  end when;
  annotation(experiment(StopTime = 1, Interval = 0.25));
end AlgorithmSwap;
"""


def test_a_when_algorithm_reads_the_values_at_entry_then_its_own_assignments(tmp_path):
    """Modelica 11.1.2: statements run in order from the pre values: b = pre(a) = 1, then
    a = 5 and c = a + 1 = 6 (a statement after an assignment sees it). Before the flattener
    flagged algorithm when-clauses, b read the new a (5)."""
    from pshev_dsl import api

    path = tmp_path / "swap.pshev"
    path.write_text(ALGORITHM_SWAP)
    res = api.load(str(path)).simulate(progress=False)
    assert (res["a"][-1], res["b"][-1], res["c"][-1]) == (5.0, 1.0, 6.0)
    assert (res["a"][0], res["b"][0], res["c"][0]) == (1.0, 0.0, 0.0)
