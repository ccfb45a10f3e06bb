"""A cached result or stored artefact edited after it was written is never published.

A value edited by hand in ``out/<car>/.cache`` and a weight edited in the aero network artefact are
caught by their recorded sha256 on the next run: that stage recomputes (the others stay cached), the
refusal is in the run summary, and the published values are the computed ones.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from tests.flows.test_full_car import _run, _task_states

pytestmark = pytest.mark.slow


def _cached(out_dir: Path, stage: str) -> tuple[Path, dict]:
    from prefect._internal.result_records import ResultRecord

    for path in sorted((out_dir / ".cache").iterdir()):
        value: object = ResultRecord.deserialize(path.read_bytes()).result
        if isinstance(value, dict) and value.get("stage") == stage:
            return path, value
    raise AssertionError(f"no cached result of {stage} under {out_dir / '.cache'}")


def test_edited_cache_and_artefact_are_recomputed_not_published(short_run_copy):
    car_copy, out = short_run_copy.car, short_run_copy.out  # a good cold run (tests/flows/shared_run.py)
    car_out = out / "f3-ref"
    good = json.loads((car_out / "parameters.json").read_text())
    torque = good["stages"]["braking"]["max_brake_torque_front"]["value"]
    # 2 BB p A R mu by hand (tests/flows/test_full_car.py): the value that must be published
    assert torque == pytest.approx(2 * 0.6 * 120e5 * 4072e-6 * 0.115 * 0.45, rel=1e-12)

    # 1. a value edited by hand in the cached result of the braking stage
    path, _ = _cached(car_out, "braking")
    raw = path.read_bytes()
    assert raw.count(repr(torque).encode()) >= 1
    path.write_bytes(raw.replace(repr(torque).encode(), repr(torque * 2).encode()))
    # 2. one weight edited in the aero network artefact (its sidecar still records the old sha256)
    net = car_out / good["stages"]["aero"]["network"]["value"]
    doc = json.loads(net.read_text())
    doc["layers"][0]["weights"][0][0] += 1.0
    net.write_text(json.dumps(doc))
    edited = hashlib.sha256(net.read_bytes()).hexdigest()

    state = _run(car_copy, out)
    result = state.result()
    states = _task_states(state)
    assert states["braking"] == "Completed" and states["aero_training"] == "Completed", states
    assert {
        s: states[s] for s in ("static", "tyre", "engine", "acceleration", "suspension", "aero_training_data")
    } == dict.fromkeys(("static", "tyre", "engine", "acceleration", "suspension", "aero_training_data"), "Cached")
    refused = "\n".join(result["integrity"])
    assert "stage braking: cached result" in refused and "differs from its parameters artefact" in refused
    assert "stage aero_training: cached result" in refused and "aero_nn__" in refused

    new = json.loads((car_out / "parameters.json").read_text())
    assert new["stages"]["braking"]["max_brake_torque_front"]["value"] == torque
    published = (car_out / "aero_nn.json").read_bytes()
    assert hashlib.sha256(published).hexdigest() != edited
    record = new["artefacts"]["aero_training"]
    rec = next(r for r in record.values() if r["path"] == new["stages"]["aero"]["network"]["value"])
    assert hashlib.sha256(published).hexdigest() == rec["sha256"]
    side = json.loads((car_out / (rec["path"] + ".json")).read_text())
    assert side["sha256"] == rec["sha256"]
