"""A run that fails writes the rows computed before the failure, marked partial (as
Modelica tools do); the CLI exits 2 with the message and no traceback."""
from __future__ import annotations

import math

import numpy as np
import pytest

from helpers import model_path, read_csv
from pshev_dsl import api, cli
from pshev_dsl.diagnostics import SimulationError

MODELS = model_path("numbers.pshev")
T_ZENO = math.sqrt(2 / 9.81) * (1 + 2 * 0.7 / 0.3)


def test_the_error_carries_the_rows_before_the_failure():
    with pytest.raises(SimulationError) as err:
        api.load(MODELS, model="Numbers.Ball").simulate(method="DOPRI5", progress=False)
    part = err.value.partial
    assert part.stats.partial
    assert any("partial" in n for n in part.stats.notes)
    assert 0 < len(part.time) < 501 and part.time[-1] < T_ZENO
    assert np.all(part.time[1:] > part.time[:-1])
    assert np.all(np.isfinite(part["h"])) and np.min(part["h"]) > -1e-6  # above the floor
    np.testing.assert_allclose(part["h"][:40], 1 - 0.5 * 9.81 * part.time[:40] ** 2, atol=1e-9)


def test_the_cli_writes_the_partial_csv_and_exits_2(tmp_path, capsys):
    out = tmp_path / "ball.csv"
    code = cli.main(["simulate", MODELS, "--model", "Numbers.Ball", "--out", str(out),
                     "--method", "LSODA"])
    err = capsys.readouterr().err
    assert code == 2
    assert "partial" in err and "Zeno" in err and "Traceback" not in err
    data = read_csv(out)
    assert 0 < len(data["time"]) < 501 and data["time"][-1] < T_ZENO
