"""The documentation lists what the code defines (so the two cannot drift apart silently)."""

from pathlib import Path

from carparam.vehicle import PARAMETERS

REPO = Path(__file__).resolve().parents[2]


def test_vehicle_xml_doc_lists_every_parameter():
    text = (REPO / "docs" / "vehicle-xml.md").read_text()
    missing = [name for name in PARAMETERS if f"`{name}`" not in text]
    assert missing == []


def test_reference_mapping_maps_every_parameter_that_the_reference_xml_has():
    import tomllib

    mapping = tomllib.loads((REPO / "data/cars/f3-ref/mappings/vehicle.toml").read_text())["parameters"]
    assert set(mapping) == set(PARAMETERS)


def test_nomenclature_keys_follow_the_convention():
    import re

    from carparam.nomenclature import key_problems

    text = (REPO / "docs" / "nomenclature.md").read_text()
    section = "\n".join(ln for ln in text.split("## Parameter keys", 1)[1].splitlines() if ln.startswith("| "))
    keys = {k.replace("<axle>", "front").replace("<coef>", "Cx").replace("<comparison>", "network_vs_logged")
            .replace("<mean/p99/max>", "p99") for k in re.findall(r"`([A-Za-z0-9_<>/]+)`", section)}
    keys = {k for k in keys if "_" in k and "<" not in k and not k.startswith(("max_pressure", "settle_"))}
    assert len(keys) >= 50            # the table was parsed (60 distinct keys today)
    assert [p for k in sorted(keys) for p in key_problems(k)] == []
