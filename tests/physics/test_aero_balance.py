"""The aero-balance stage: front downforce share of a map that is linear in the ride heights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from carparam.aero.defaults import INPUT_NAMES, OUTPUT_NAMES
from carparam.aero.maps import AeroMap
from carparam.errors import InputFileError
from carparam.inputs import CarInputs
from carparam.results import ParameterValue, StageResult
from carparam.stage import StageInputs, UpstreamResult
from carparam.stage_key import stage_car
from carparam.stages.aero_balance import STAGE, downforce_share_front
from tests.tasks.cars import REFERENCE

AXES = {
    "front_ride_height": np.array([0.010, 0.030, 0.050]),
    "rear_ride_height": np.array([0.020, 0.050, 0.080]),
    "yaw_angle": np.array([-0.1, 0.1]),
    "roll_angle": np.array([-0.1, 0.1]),
    "steer_angle": np.array([-0.1, 0.1]),
}


def _linear_map() -> AeroMap:
    """Czf = 2 - 20 hf, Czr = 3 - 10 hr [m2]: multilinear interpolation reproduces them exactly."""
    grid = np.meshgrid(*(AXES[n] for n in INPUT_NAMES), indexing="ij")
    tables = {n: np.zeros(grid[0].shape) for n in OUTPUT_NAMES}
    tables["Czf"] = 2.0 - 20.0 * grid[0]
    tables["Czr"] = 3.0 - 10.0 * grid[1]
    return AeroMap(AXES, tables, source="linear test map")


def _run(static_front: float, static_rear: float, **options):
    car = CarInputs.from_folder(REFERENCE, experiments=[])
    static = StageResult(
        "static",
        {"ride_height_front": ParameterValue(static_front, "m"), "ride_height_rear": ParameterValue(static_rear, "m")},
    )
    inputs = StageInputs(stage_car(STAGE, car), {"static": UpstreamResult(static, {}, Path("."))})
    return STAGE.run(inputs, STAGE.Options(**options)), car


def test_share_by_hand():
    # at 30 / 50 mm: Czf = 1.4, Czr = 2.5; 10 mm lower: Czf = 1.6, Czr = 2.6
    assert downforce_share_front(_linear_map(), 0.030, 0.050) == pytest.approx(1.4 / 3.9, rel=1e-12)
    assert downforce_share_front(_linear_map(), 0.020, 0.040) == pytest.approx(1.6 / 4.2, rel=1e-12)


def test_ride_height_outside_the_map_is_one_message():
    with pytest.raises(InputFileError, match="front_ride_height"):
        downforce_share_front(_linear_map(), 0.005, 0.050)


def test_stage_on_the_reference_car_map():
    result, car = _run(0.035, 0.060, ride_height_drop_m=0.012)
    from carparam.aero.maps import parse_aero_element

    aero_map = parse_aero_element(car.vehicle.group("aero"))
    p = {k: v.value for k, v in result.parameters.items()}
    assert p["downforce_share_static_front"] == pytest.approx(downforce_share_front(aero_map, 0.035, 0.060))
    assert p["downforce_share_lowered_front"] == pytest.approx(downforce_share_front(aero_map, 0.023, 0.048))
    assert p["downforce_share_shift_front"] == pytest.approx(
        p["downforce_share_lowered_front"] - p["downforce_share_static_front"]
    )
    assert 0.0 < p["downforce_share_static_front"] < 1.0
    assert set(p) == set(STAGE.publishes)
