"""The consistency stage through the contract: the model filled from upstream results, skipped without a vehicle."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose
from synthetic_car import synthetic_doc, synthetic_network, synthetic_parameters
from test_consistency import own_reference

from carparam.inputs import CarInputs
from carparam.results import ParameterValue, StageResult
from carparam.stage import StageInputs, UpstreamResult
from carparam.stages.consistency import REFERENCE_STAGE, STAGE, model_from_upstream

REPO = Path(__file__).resolve().parents[2]
PUBLISHED = {"aero_validation": "aero"}


def _result(stage: str, table: dict) -> StageResult:
    return StageResult(
        stage,
        {
            k: ParameterValue(e["value"], e["unit"], extra={x: y for x, y in e.items() if x not in ("value", "unit")})
            for k, e in table.items()
        },
    )


def _upstream(tmp_path: Path) -> dict:
    doc = synthetic_doc()["stages"]
    net = tmp_path / "aero_nn.json"
    synthetic_network().save(net)
    sha = hashlib.sha256(net.read_bytes()).hexdigest()
    up = {
        "aero_training": UpstreamResult(
            StageResult("aero_training"), {"aero_nn": {"path": "aero_nn.json", "sha256": sha}}, tmp_path
        )
    }
    for stage in ("static", "braking", "tyre", "engine", "traction", "suspension", "aero_validation"):
        up[stage] = UpstreamResult(_result(stage, doc[PUBLISHED.get(stage, stage)]), {}, tmp_path)
    return up


def test_model_from_upstream_is_the_model_of_the_published_tables(tmp_path):
    car = CarInputs.from_folder(REPO / "data" / "cars" / "f3-ref", experiments=[])
    model = model_from_upstream(StageInputs(car, _upstream(tmp_path)))
    direct = synthetic_parameters()
    assert model.params.tyre_front == direct.tyre_front and model.params.mass_kg == direct.mass_kg
    assert_allclose(model.params.traction_wheel_torque_nm, direct.traction_wheel_torque_nm)


def test_stage_against_its_own_model_has_no_error(tmp_path):
    from carparam.model import DoubleTrackModel, ModelOptions

    car = CarInputs.from_folder(REPO / "data" / "cars" / "f3-ref", experiments=[])
    up = _upstream(tmp_path)
    reference = own_reference(DoubleTrackModel(synthetic_parameters(), ModelOptions()))
    up[REFERENCE_STAGE] = UpstreamResult(_result(REFERENCE_STAGE, reference), {}, tmp_path)
    res = STAGE.run(StageInputs(car, up), STAGE.Options())
    errs = [p.value for k, p in res.parameters.items() if k.endswith("_rel_error")]
    # 100 / 200 / 300 km/h, the trace, braking 300-50 km/h, 11 cornering speeds
    assert len(errs) == 16 and np.allclose(errs, 0.0, atol=1e-12)
    figs = STAGE.figures(res, tmp_path / "figs")
    assert len(figs) == 3 and all(Path(f).stat().st_size > 1000 for f in figs)


def test_a_car_without_a_vehicle_model_skips_the_stage():
    car = CarInputs.from_folder(REPO / "data" / "cars" / "f3-ref", experiments=[])
    reason = STAGE.skip_reason(car)
    assert reason is not None and "vehicle" in reason


def test_the_options_table_loads_from_car_toml(tmp_path):
    """``[options.consistency]`` as docs/consistency.md documents it: accepted, and its values reach the stage."""
    import shutil

    from carparam.io.car import load_car

    car_dir = tmp_path / "car"
    shutil.copytree(REPO / "data" / "cars" / "f3-ref", car_dir, ignore=shutil.ignore_patterns("fmus"))
    with open(car_dir / "car.toml", "a") as f:
        f.write("\n[options.consistency]\nair_density_kg_m3 = 1.18\nacceleration_speeds_kmh = [100, 150]\n")
    car = load_car(car_dir)
    opts = STAGE.Options.from_table(car.stage_options("consistency"), stage="consistency", path=car_dir / "car.toml")
    assert opts.air_density_kg_m3 == 1.18 and opts.acceleration_speeds_kmh == (100.0, 150.0)


def test_every_option_table_the_docs_name_loads():
    """Each ``[options.<name>]`` of docs/ and the README is a table some stage or flow reads."""
    import re

    from carparam.io.car import known_option_tables

    tables = known_option_tables()

    examples = {"tyres", "axle_share"}  # car-toml.md's refused example, architecture.md's new-stage example
    texts = [p.read_text() for p in (REPO / "docs").glob("*.md")] + [(REPO / "README.md").read_text()]
    named = {m for t in texts for m in re.findall(r"\[options\.([a-z_]+)\]", t)} - examples
    assert "consistency" in named and named <= tables, sorted(named - tables)
