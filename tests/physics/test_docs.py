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


def test_laptime_doc_lists_every_model_key():
    from carparam.model.keys import MODEL_KEYS

    text = (REPO / "docs" / "laptime.md").read_text()
    missing = [f"{r.stage}.{r.key}" for r in MODEL_KEYS if f"| `{r.stage}` | `{r.key}` |" not in text]
    assert missing == []
