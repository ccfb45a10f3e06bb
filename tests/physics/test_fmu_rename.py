"""The reference car's FMUs with their variables renamed (``refcar.build --rename``): the same numbers.

A renamed FMU is the reference FMU as another tool would name it (``tests/resources/own_cars/dymola/
fmu_renames.toml``, Dymola-style component paths): run with the same start values under the mapped
names, every output is bit-identical to the original's output of the same own name.
"""

from __future__ import annotations

import os
import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from refcar.build import build_car_fmus, read_renames
from refcar.fmubuild import BuildError, read_model_spec, rename_variables

REPO = Path(__file__).resolve().parents[2]
RENAMES = REPO / "tests" / "resources" / "own_cars" / "dymola" / "fmu_renames.toml"

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None, reason="needs gcc")

#: experiment -> (run length [s], start values by own name): short runs that move every output
RUNS = {
    "static": (0.5, {}),
    "acceleration": (1.0, {"vehicle_speed_start": 30.0}),
    "vehicle_dynamics": (
        1.0,
        {"initial_speed": 30.0, "speed_target": 32.0, "steer_mode": 0.0, "steering_wheel_angle": 0.3, "throttle": 0.5},
    ),
}


def _names(fmu: Path) -> list[str]:
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return [sv.attrib["name"] for sv in root.iter("ScalarVariable")]


@pytest.fixture(scope="module")
def renamed(reference_car_built, tmp_path_factory):
    out = tmp_path_factory.mktemp("renamed")
    return build_car_fmus(reference_car_built, only=list(RUNS), renames=read_renames(RENAMES), out_dir=out)


@pytest.mark.slow  # builds three renamed FMUs with gcc (the vehicle model's alone: about 40 s on 2 busy cores)
@pytest.mark.parametrize("experiment", list(RUNS))
def test_renamed_fmu_gives_bit_identical_outputs(reference_car_built, renamed, experiment):
    from carparam.fmu.simulate import simulate_fmu
    from carparam.io.car import load_car

    table = read_renames(RENAMES)[experiment]
    original = load_car(reference_car_built).experiments[experiment]["fmu"]
    own, new = _names(original), _names(renamed[experiment])
    assert len(own) == len(new)
    mapped = [table.get(n, n) for n in own]
    assert new == mapped  # every renamed variable in its place, the others as they were
    assert not set(table) & set(new)
    stop, starts = RUNS[experiment]
    ref = simulate_fmu(original, start_values=starts, stop_time=stop)
    got = simulate_fmu(
        renamed[experiment], start_values={table.get(k, k): v for k, v in starts.items()}, stop_time=stop
    )
    outputs = [n for n in ref.dtype.names or () if n != "time"]
    assert len(outputs) > 5 and sum(n in table for n in outputs) >= 9
    np.testing.assert_array_equal(got["time"], ref["time"])
    for name in outputs:
        np.testing.assert_array_equal(got[table.get(name, name)], ref[name], err_msg=name)
    moving = [n for n in outputs if np.ptp(ref[n]) > 0]
    assert moving, "the run moves no output: the comparison would prove nothing"


def test_a_rename_of_an_unknown_variable_or_onto_a_taken_name_is_refused():
    spec = read_model_spec(REPO / "src" / "refcar" / "fmus" / "static")
    with pytest.raises(BuildError, match="'no_such_variable': no such variable"):
        rename_variables(spec, {"no_such_variable": "x"})
    with pytest.raises(BuildError, match="would both be named 'cog_x'"):
        rename_variables(spec, {"cog_z": "cog_x"})
    assert [v.name for v in rename_variables(spec, {"cog_z": "vehicle.cog.r_0[3]"}).variables].count(
        "vehicle.cog.r_0[3]"
    ) == 1
