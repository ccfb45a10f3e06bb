"""FMU suggestions on Dymola-style names: a driver model's inputs, Modelica's ``a_y``, a target is not
the measured value, and an FMU parameter whose suggested source disagrees with the FMU's own value."""

from __future__ import annotations

from carparam.carfolder.scaffold import (
    FmuVariable,
    _parameter_sources,
    _tokens,
    _value_disagrees,
    suggest_fmu_variables,
)
from carparam.signals import VEHICLE_DYNAMICS

VARIABLES = [
    FmuVariable("driver.steerRampRate", "parameter", "rad/s", "steering-wheel angle ramp rate [rad/s]", "0.05"),
    FmuVariable("rev_limit_rpm", "parameter", "rpm", "rev limiter (throttle ramps to 0 above it) [rpm]", "9000"),
    FmuVariable("driver.throttle", "input", "1", "throttle pedal 0..1 [1]", "0.0"),
    FmuVariable("vehicle.a_y", "output", "m/s2", "lateral acceleration (body y) [m/s2]"),
    FmuVariable("ay_target", "output", "m/s2", "lateral-acceleration target (steer_mode 2) [m/s2]"),
    FmuVariable("driver.r_CM[1]", "output", "m", "driver centre of mass x [m]"),
]


def _best(section: str, name: str):
    signals = tuple(s for s in VEHICLE_DYNAMICS if s.name == name and s.section == section)
    cands = suggest_fmu_variables(signals, VARIABLES)[(section, name)]
    return cands[0].name if cands else None


def test_a_driver_models_inputs_are_suggested_its_mass_properties_are_not():
    assert _best("inputs", "steer_ramp_rate") == "driver.steerRampRate"  # not the rev limit (also an angular speed)
    assert _best("inputs", "throttle") == "driver.throttle"
    assert _best("signals", "x_position") is None  # the driver's CoG x is not the vehicle's position


def test_modelica_axis_names_and_targets():
    assert {"ay", "y"} <= _tokens("vehicle.a_y") and "vx" in _tokens("body.v_x")
    assert _best("signals", "ay") == "vehicle.a_y"  # the target of the lateral controller is not ay


def test_a_source_off_the_fmus_own_start_value_is_doubtful():
    sprung = FmuVariable("sprung_mass", "parameter", "kg", "sprung mass (chassis + driver + ballast) [kg]", "587.0")
    assert "not the FMU's own start value 587" in _value_disagrees(sprung, 497.0)  # the chassis alone
    assert _value_disagrees(sprung, 587.0) == ""
    assert _value_disagrees(FmuVariable("x", "parameter", "mm", "", "287.5"), 0.2875) == ""  # in the FMU's unit
    assert _value_disagrees(FmuVariable("x", "parameter", "kg", "", "0.0"), 10.0) == ""  # no value to compare


def test_words_only_in_an_fmu_parameters_description_do_not_make_a_source():
    track = FmuVariable("track", "parameter", "m", "design track, for the ARB MR [m]", "1.5")
    assert _parameter_sources([track], {}, {}) == []  # not rear.arb_motion_ratio (m/rad is a length)


def test_the_sprung_bodys_cog_is_not_the_cars():
    from carparam.signals import EXPERIMENT_SIGNALS

    variables = [
        FmuVariable("vehicle.r_CM[3]", "output", "m", "total CoG height above ground [m]"),
        FmuVariable("sprung_cog_z", "output", "m", "sprung CoG height above ground [m]"),
    ]
    signals = tuple(s for s in EXPERIMENT_SIGNALS["static"] if s.name == "cog_z")
    assert suggest_fmu_variables(signals, variables)[("signals", "cog_z")][0].name == "vehicle.r_CM[3]"
