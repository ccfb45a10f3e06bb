"""``carparam new-car --fmu vehicle_dynamics=...``: the full-vehicle experiment's mapping and options."""

from __future__ import annotations

import tomllib

from carparam.carfolder.check import mapping_signal_problems
from carparam.carfolder.scaffold import CONFIRM, scaffold_car
from carparam.fmu.mapping import read_experiment_mapping


def _entries(doc: dict, section: str) -> dict:
    return {k: v["variable"] for k, v in doc.get(section, {}).items()}


def test_vehicle_dynamics_mapping_and_options_are_scaffolded(reference_car_built, tmp_path):
    car = reference_car_built
    scaffold_car(
        tmp_path / "car", xml=car / "vehicle.xml", fmus={"vehicle_dynamics": car / "fmus" / "vehicle_dynamics.fmu"}
    )
    mapping = tmp_path / "car" / "mappings" / "vehicle_dynamics.toml"
    text = "\n".join(ln.removeprefix(CONFIRM) for ln in mapping.read_text().splitlines())
    mapping.write_text(text)
    got, want = tomllib.loads(text), tomllib.loads((car / "mappings" / "vehicle_dynamics.toml").read_text())
    # known answer: the reference car's hand-written mapping
    for section in ("inputs", "signals"):
        have = _entries(got, section)
        assert {k: have.get(k) for k in _entries(want, section)} == _entries(want, section), section
    assert mapping_signal_problems("vehicle_dynamics", read_experiment_mapping(mapping)) == []
    toml = (tmp_path / "car" / "car.toml").read_text()
    # the rack ratio from the FMU's own start value (0.0111 m/rad); the procedure's required fields to write
    assert f"{CONFIRM}rack_ratio_m_per_rad = 0.0111   #" in toml
    assert "\n# acceleration_stop_time_s = ?   #" in toml  # not a suggestion: accepting all keeps valid TOML
    tomllib.loads("\n".join(ln.removeprefix(CONFIRM) for ln in toml.splitlines()))
    assert "# traction_control_slip_target = 0.08" in toml
