"""Reference manoeuvres (carparam.stages.reference_manoeuvres) on the reference car's vehicle FMU: results and bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from manoeuvre_runs import run_case

from carparam.errors import FmuError, InputFileError, StageError
from carparam.fmu.simulate import simulate_fmu
from carparam.manoeuvres.analysis import analyse_acceleration, analyse_cornering
from carparam.manoeuvres.cases import SIGNALS, acceleration_case, cornering_case
from carparam.manoeuvres.plots import plot_acceleration, plot_braking, plot_cornering, plot_gg
from carparam.manoeuvres.run import run_reference_manoeuvres
from carparam.stages.reference_manoeuvres import ManoeuvreOptions, publish_reference_manoeuvres


@pytest.fixture(scope="module")
def setup(reference_car_built):
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.io.car import load_car

    car = load_car(reference_car_built)
    exp = car.experiments["vehicle_dynamics"]
    mapping = read_experiment_mapping(exp["mapping"])
    options = ManoeuvreOptions.from_dict(car.stage_options("reference_manoeuvres"))
    return car, str(exp["fmu"]), mapping, options


def _run(fmu, mapping, case, **overrides):
    return run_case(fmu, mapping, case, **overrides)


def test_options_of_the_reference_car_and_every_problem_at_once(setup):
    car, _, _, options = setup
    assert options.cornering_speeds_kmh == tuple(float(v) for v in range(60, 261, 20))
    bad = dict(car.stage_options("reference_manoeuvres"))
    bad["lock_slip"] = 0.1
    del bad["braking_end_speed_kmh"]
    with pytest.raises(InputFileError) as info:
        ManoeuvreOptions.from_dict(bad, "car.toml")
    text = str(info.value)
    assert text.startswith("car.toml: [options.reference_manoeuvres] ")
    assert "lock_slip = 0.1: unknown option" in text
    assert "braking_end_speed_kmh missing; expected a value (braking down to this speed [km/h])" in text


def test_inputs_from_the_car_folder(setup):
    from carparam.stages.reference_manoeuvres import manoeuvre_inputs

    car, fmu, _, options = setup
    inp = manoeuvre_inputs(car)
    assert inp.fmu_path == fmu and inp.options == options
    assert inp.brake_bias_front == 0.6 and inp.wheelbase_m == pytest.approx(2.88)


@pytest.mark.slow  # every manoeuvre on the vehicle FMU (about 30 s)
def test_stage_publishes_consistent_truth_curves(setup, tmp_path):
    car, fmu, mapping, options = setup
    opts = options.model_copy(
        update=dict(
            cornering_speeds_kmh=(100.0, 200.0),
            braking_pressure_steps=4,
            gg_speeds_kmh=(150.0,),
            gg_lateral_fractions=(0.0, 0.5, 0.85),
        )
    )
    bias = car.stage_options("braking")["brake_bias_front"]
    full = run_reference_manoeuvres(fmu, mapping, opts, brake_bias_front=bias, wheelbase_m=2.88, n_jobs=2)
    result = publish_reference_manoeuvres(full, opts)
    from carparam.nomenclature import key_problems

    table = result.parameter_table()
    for key in (
        "acceleration_time",
        "acceleration_speed",
        "acceleration_distance",
        "braking_time",
        "braking_speed",
        "braking_distance",
        "braking_start_speed",
        "braking_end_speed",
        "braking_pressure",
        "cornering_speed",
        "cornering_ay_max",
        "cornering_understeer_gradient",
        "gg_ax",
        "gg_ay",
        "gg_speed",
    ):
        assert key in table, key
        assert key_problems(key) == []
    val = result.value
    # distance is the integral of speed (trapezoid on the published 0.05 s grid)
    t, v, x = (np.asarray(val(k)) for k in ("acceleration_time", "acceleration_speed", "acceleration_distance"))
    assert t[0] == 0.0 and v[0] < 0.1 and x[0] == 0.0
    assert abs(np.trapezoid(v, t) - x[-1]) / x[-1] < 2e-3
    tb, vb, xb = (np.asarray(val(k)) for k in ("braking_time", "braking_speed", "braking_distance"))
    assert abs(np.trapezoid(vb, tb) - xb[-1]) / xb[-1] < 2e-3
    # braking from 250 km/h (top speed is higher) to 50 km/h; the pressure locks no wheel
    assert val("braking_start_speed") == pytest.approx(250 / 3.6)
    assert val("braking_end_speed") <= 50 / 3.6
    assert full.braking.largest_slip <= opts.lock_slip_ratio
    assert 0.0 < val("braking_pressure") <= opts.braking_pressure_max_bar * 1e5
    # one constant pressure, limited by locking at the low-downforce end: a mean deceleration above
    # 1 g and below what the tyres' peak friction with full downforce could give
    decel = (vb[0] - vb[-1]) / tb[-1] / 9.80665
    assert 1.0 < decel < 3.5
    # more downforce at 200 km/h: a higher limit than at 100 km/h; the limit is a real maximum
    ay = val("cornering_ay_max")
    assert ay[1] > ay[0] > 1.3 * 9.80665
    assert val("cornering_limit") == ["maximum", "maximum"]
    curves = result.tables["cornering_curves"].frame
    assert sorted(set(curves["speed"])) == pytest.approx([100 / 3.6, 200 / 3.6])
    for _, one in curves.groupby("speed"):
        assert np.all(np.diff(one["ay"]) > 0)
    # g-g at 150 km/h: braking and driving points, less of each the more lateral acceleration is held
    ax, ayg = np.asarray(val("gg_ax")), np.asarray(val("gg_ay"))
    brake, drive = ax[0::2], ax[1::2]
    assert np.all(brake < 0) and np.all(drive > 0)
    assert np.all(np.diff(-brake) < 0) and np.all(np.diff(drive) < 0)
    lim = np.interp(150 / 3.6, val("cornering_speed"), ay)
    assert np.allclose(ayg[4:], 0.85 * lim, rtol=0.04) and np.allclose(ayg[:2], 0.0, atol=0.3)
    for fig in (plot_acceleration(full), plot_braking(full), plot_cornering(full), plot_gg(full)):
        fig.savefig(tmp_path / "f.png")
        assert (tmp_path / "f.png").stat().st_size > 1000


def _stopped(fmu, mapping, case):
    """A case's run ended by its ``stop_when``, as semantic signals."""
    return run_case(fmu, mapping, case, stop=True)


def test_a_run_ended_at_its_decision_point_gives_the_result_of_the_whole_run(setup):
    """Cornering at 200 km/h (limit near t = 12.6 s of 40 s) and braking at 40 bar from 250 km/h
    end early, their samples the leading ones of the whole run, and analyse to the same figures
    bit for bit: the analysis reads nothing after the decision point."""
    from carparam.manoeuvres.analysis import analyse_braking_run, cornering_end
    from carparam.manoeuvres.cases import braking_case

    car, fmu, mapping, options = setup
    v = 200 / 3.6
    case = cornering_case(mapping, options, v)
    whole, short = _run(fmu, mapping, case), _stopped(fmu, mapping, case)
    n = short["time"].size
    assert n < 0.5 * whole["time"].size
    assert all(np.array_equal(short[k], whole[k][:n]) for k in whole)
    end = cornering_end(whole, v, options.steady_body_slip_rate_max_rad_per_s, options.steady_speed_error_max_m_per_s)
    assert end is not None and end < n <= end + 11  # the first check (every 0.1 s) at or after it
    a, b = analyse_cornering(whole, options, v, 2.88), analyse_cornering(short, options, v, 2.88)
    assert a.limit == b.limit == "maximum" and a.ay_max_m_s2 == b.ay_max_m_s2
    assert a.understeer_gradient_rad_per_m_s2 == b.understeer_gradient_rad_per_m_s2
    assert np.array_equal(a.steer_rad, b.steer_rad) and np.array_equal(a.body_slip_rad, b.body_slip_rad)
    brake = braking_case(mapping, options, 250 / 3.6, 40e5, car.stage_options("braking")["brake_bias_front"])
    whole, short = _run(fmu, mapping, brake), _stopped(fmu, mapping, brake)
    assert short["time"].size < 0.6 * whole["time"].size and short["speed"][-1] <= 50 / 3.6
    ba, bb = analyse_braking_run(whole, options, 40e5), analyse_braking_run(short, options, 40e5)
    assert ba.largest_slip == bb.largest_slip and np.array_equal(ba.distance_m, bb.distance_m)


def test_cornering_that_never_reaches_its_limit(setup):
    _, fmu, mapping, options = setup
    case = cornering_case(mapping, options, 100 / 3.6)
    sig = _run(fmu, mapping, dataclasses.replace(case, stop_time=8.0))
    with pytest.raises(
        StageError,
        match=r"cornering at 100 km/h: lateral acceleration still rising when the stop "
        r"time 8.0 s came \(reached \d+\.\d\d m/s2 at steering-wheel angle",
    ):
        analyse_cornering(sig, options, 100 / 3.6, 2.88)


def test_a_cornering_speed_without_a_steady_limit_is_skipped_with_its_reason(setup):
    """One run cut before its limit: that speed skipped (the reason said), the other speed stands."""
    from carparam.manoeuvres.analysis import analyse_cornering_runs

    _, fmu, mapping, options = setup
    short = _run(fmu, mapping, dataclasses.replace(cornering_case(mapping, options, 100 / 3.6), stop_time=8.0))
    full = _run(fmu, mapping, cornering_case(mapping, options, 100 / 3.6))
    corners, skipped = analyse_cornering_runs([short, full], options, [100 / 3.6, 100 / 3.6], 2.88)
    assert len(corners) == 1 and corners[0].ay_max_m_s2 > 15.0
    assert len(skipped) == 1 and skipped[0][0] == 100 / 3.6
    assert "lateral acceleration still rising when the stop time 8.0 s came" in skipped[0][1]
    with pytest.raises(StageError, match=r"cornering: no speed reached a steady limit; expected at least one: "):
        analyse_cornering_runs([short], options, [100 / 3.6], 2.88)


def test_speed_controller_that_cannot_hold_its_target(setup):
    _, fmu, mapping, options = setup
    case = cornering_case(mapping, options, 150 / 3.6)
    open_driveline = mapping.extra["inputs"]["driveline_mode"]["variable"]
    sig = _run(fmu, mapping, dataclasses.replace(case, stop_time=10.0), **{open_driveline: 0.0})
    with pytest.raises(StageError, match=r"cornering at 150 km/h: the speed controller could not hold 41.67 m/s"):
        analyse_cornering(sig, options, 150 / 3.6, 2.88)


def test_acceleration_that_never_reaches_top_speed(setup):
    _, fmu, mapping, options = setup
    sig = _run(fmu, mapping, dataclasses.replace(acceleration_case(mapping, options), stop_time=6.0))
    with pytest.raises(StageError, match=r"acceleration: top speed not reached within the stop time"):
        analyse_acceleration(sig, options.model_copy(update={"acceleration_stop_time_s": 6.0}))


@pytest.mark.slow  # runs the vehicle FMU (about 6 s)
def test_kinematics_table_that_does_not_cover_the_travel(setup, tmp_path):
    """A vehicle FMU built with +-4 mm tables stops at the first wheel travel outside them (here while
    it settles under the downforce of 200 km/h, before t = 0)."""
    from carparam.aero.maps import parse_aero_element
    from carparam.tyre import read_tir
    from refcar.fmubuild import build_fmu
    from refcar.kinematics import read_kinematics_xml
    from refcar.vehicle import MODEL_DIR, vehicle_build_inputs

    car, _, mapping, options = setup
    v = car.read_vehicle()
    tyres = {a: read_tir(v.resolve_path(v[f"{a}.tyre_file"])) for a in ("front", "rear")}
    start, sources = vehicle_build_inputs(
        v,
        tyres,
        read_kinematics_xml(car.vehicle_xml),
        parse_aero_element(v.group("aero"), path=str(car.vehicle_xml)),
        table_options={"travel_range_m": (-0.004, 0.004), "travel_step_m": 0.002},
    )
    small = build_fmu(MODEL_DIR, tmp_path / "vehicle_small.fmu", start, sources)
    case = cornering_case(mapping, options, 200 / 3.6)
    with pytest.raises(
        FmuError,
        match=r"(front|rear) axle wheel travel -?\d+\.\d\d mm at t = -?\d+\.\d+ s is outside "
        r"the kinematics table \[-4\.0, 4\.0\] mm",
    ):
        simulate_fmu(
            small,
            start_values=case.start_values,
            stop_time=case.stop_time,
            step_size=0.01,
            output=mapping.output_variables(SIGNALS),
        )


def test_a_tyre_source_of_the_vehicle_mapping_reads_the_tyre_file_the_vehicle_names(tmp_path):
    """``tir.front:`` / ``tir.rear:`` in the vehicle-dynamics ``[parameters]`` (as new-car suggests them for
    a user's FMU) take the .tir's value of the axle's tyre file, in SI; a .tir edit reaches the run."""
    import shutil
    from pathlib import Path

    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.io.car import load_car
    from carparam.manoeuvres.cases import mapping_parameters

    ref = Path(__file__).resolve().parents[2] / "data" / "cars" / "f3-ref"
    car = tmp_path / "car"
    shutil.copytree(ref, car, ignore=shutil.ignore_patterns("fmus"))
    text = (car / "mappings" / "vehicle_dynamics.toml").read_text()
    extra = (
        'tyre_stiffness_front = { source = "tir.front:VERTICAL_STIFFNESS", unit = "kN/m" }\n'
        'tyre_stiffness_rear = { source = "tir.rear:VERTICAL_STIFFNESS" }\n'
    )
    (car / "mappings" / "vehicle_dynamics.toml").write_text(text.replace("[parameters]\n", "[parameters]\n" + extra, 1))
    rear = car / "tyres" / "rear.tir"
    rear.write_text(rear.read_text().replace("VERTICAL_STIFFNESS       = 280000", "VERTICAL_STIFFNESS       = 251000"))
    mapping = read_experiment_mapping(car / "mappings" / "vehicle_dynamics.toml")
    values = mapping_parameters(mapping, load_car(car).read_vehicle())
    assert values["tyre_stiffness_front"] == pytest.approx(240.0)  # 240000 N/m in the entry's kN/m
    assert values["tyre_stiffness_rear"] == pytest.approx(251000.0)
    assert values["spring_rate_front"] > 0  # the vehicle: sources still there
