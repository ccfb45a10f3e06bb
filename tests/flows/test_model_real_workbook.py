"""The simplified model filled from a real workbook of the reference car (the session's reference run,
tests/flows/conftest.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytestmark = pytest.mark.slow

_PENDING = ("spring_rate_front", "heave_spring_rate_front", "arb_rate_front")


def test_reference_workbook_fills_the_model_and_laps(reference_run, repo_root):
    folder = reference_run
    stages = json.loads((folder / "parameters.json").read_text())["stages"]
    if not all(k in stages.get("suspension", {}) for k in _PENDING):
        pytest.skip("the suspension stage does not publish the XML spring / heave / ARB rates yet")
    from carparam.laptime.qss import simulate_lap
    from carparam.laptime.track import read_track
    from carparam.model import DoubleTrackModel, build_envelope, read_model_parameters, solve_max_lateral

    model = DoubleTrackModel(read_model_parameters(folder))
    p = model.params
    assert p.mass_kg == stages["static"]["total_mass"]["value"]
    lat = solve_max_lateral(model, [60 / 3.6, 200 / 3.6])
    # grip rises with downforce; both inside the tyres' peak friction x (weight + downforce) / mass
    assert 1.0 * 9.81 < lat.ay_max_m_s2[0] < lat.ay_max_m_s2[1] < 40.0
    lap = simulate_lap(build_envelope(model), read_track(repo_root / "data/tracks/carparam_park.csv"))
    assert 60.0 < lap.lap_time_s < 150.0 and np.all(lap.speed_m_s > 0)
