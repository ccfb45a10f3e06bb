"""Aero-balance stage: the front share of the downforce at the static and at a lowered ride height.

The share is ``Czf / (Czf + Czr)`` of the car's aero map (the vehicle XML's ``<aero>`` element,
multilinear interpolation) at zero yaw, roll and steer: once at the static stage's ride heights,
once with both axles lowered by ``[options.aero_balance] ride_height_drop_m`` (the car at speed).
The shift between the two is the balance change the lap-time model's constant-coefficient aero
does not see.
"""

from __future__ import annotations

from pydantic import Field

from carparam.errors import StageError
from carparam.results import ParameterValue, StageResult
from carparam.stage import Stage, StageInputs
from carparam.stage_options import OptionExamples, StageOptions

__all__ = ["AeroBalanceOptions", "AeroBalanceStage", "downforce_share_front", "STAGE"]


def downforce_share_front(aero_map, front_ride_height_m: float, rear_ride_height_m: float) -> float:
    """Front share of the downforce ``Czf / (Czf + Czr)`` [1] at zero yaw, roll and steer.

    Parameters
    ----------
    aero_map : carparam.aero.maps.AeroMap
        The map [SI].
    front_ride_height_m, rear_ride_height_m : float
        Ride heights [m], inside the map's axes.

    Raises
    ------
    InputFileError
        A ride height outside the map (no extrapolation), naming the input and the map's bounds.
    StageError
        No downforce at that point (``Czf + Czr <= 0``): the share is undefined.
    """
    from carparam.aero.maps import interpolate_map

    czf, czr = interpolate_map(
        aero_map.axes, aero_map.tables, [front_ride_height_m, rear_ride_height_m, 0.0, 0.0, 0.0], names=("Czf", "Czr")
    )
    if czf + czr <= 0.0:
        raise StageError(
            f"aero map: Czf + Czr = {czf + czr:.6g} m2 at ride heights {front_ride_height_m:.6g} / "
            f"{rear_ride_height_m:.6g} m; expected downforce (> 0) for a front share"
        )
    return float(czf / (czf + czr))


class AeroBalanceOptions(StageOptions):
    """``[options.aero_balance]``."""

    ride_height_drop_m: float = Field(0.010, gt=0, description="drop of both ride heights at speed [m]")


class AeroBalanceStage(Stage[AeroBalanceOptions]):
    """Static ride heights + the aero map -> front downforce share, static and lowered."""

    name = "aero_balance"
    option_examples = OptionExamples(("ride_height_drop_m", "low"), ("ride_height_drop_m", 0.0, "greater than 0"))
    description = "static ride heights + aero map -> front downforce share at two ride heights"
    files = ("vehicle_xml", "vehicle_mapping")
    experiments = ("aero_map",)  # a car with an aero map
    upstream = ("static",)
    vehicle_groups = ("aero",)
    publishes = ("downforce_share_static_front", "downforce_share_lowered_front", "downforce_share_shift_front")
    Options = AeroBalanceOptions

    def run(self, inputs: StageInputs, options: AeroBalanceOptions) -> StageResult:
        from carparam.aero.maps import parse_aero_element

        car = inputs.car
        aero_map = parse_aero_element(car.vehicle.group("aero"), path=car.vehicle_xml.path)
        static = inputs.upstream["static"].result
        front, rear = static.value("ride_height_front"), static.value("ride_height_rear")
        drop = options.ride_height_drop_m
        share = downforce_share_front(aero_map, front, rear)
        lowered = downforce_share_front(aero_map, front - drop, rear - drop)
        where = f"aero map at zero yaw, roll and steer; ride heights {front:.4g} / {rear:.4g} m"
        return StageResult(
            self.name,
            {
                "downforce_share_static_front": ParameterValue(
                    share, "1", "front share of the downforce at the static ride heights", where
                ),
                "downforce_share_lowered_front": ParameterValue(
                    lowered, "1", f"front share of the downforce, both ride heights {drop:.4g} m lower", where
                ),
                "downforce_share_shift_front": ParameterValue(
                    lowered - share, "1", "lowered minus static front share", where
                ),
            },
        )


STAGE = AeroBalanceStage()
