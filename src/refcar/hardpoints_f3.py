"""Reference hardpoints of the F3-class car (Python source until the vehicle XML holds them).

Plausible Formula-3-class geometry, chosen for this project (no public hardpoint set of the real car
exists): front track 1.60 m, rear 1.55 m, wheelbase 2.88 m, wheel-centre height 0.28 / 0.30 m.
Front: pushrod on the upright to a rocker on the chassis top (axis tilted 45 deg), steering rack
+-44 mm (about +-25 deg road-wheel steer). Rear: pushrod on the lower wishbone, fixed toe link.
Left corner, car frame (x rearward, y right, z up, origin on the ground below the front axle
centre) [m]; the right corner is the mirror image. Corner damper MR about 1.01 -> 0.91 (front) and
1.05 -> 0.94 (rear) over -30..+30 mm (mildly progressive); rocker ratio about 89 / 93 mm/rad.

The same numbers are written into ``data/cars/f3-ref/vehicle.xml`` (``<kinematics>``) by
``refcar.kinematics.to_xml``; ``tests/physics/test_kinematics.py`` checks the two agree.
"""

from refcar.kinematics import AxleKinematics, CornerHardpoints, SweepRange

__all__ = ["FRONT_LEFT", "REAR_LEFT", "AXLES"]

FRONT_LEFT = CornerHardpoints(
    lower_front_pivot=(-0.2, -0.22, 0.11),
    lower_rear_pivot=(0.22, -0.22, 0.12),
    upper_front_pivot=(-0.18, -0.3, 0.34),
    upper_rear_pivot=(0.2, -0.3, 0.35),
    lower_ball_joint=(0.0, -0.715, 0.135),
    upper_ball_joint=(0.015, -0.685, 0.425),
    tie_rod_outer=(0.11, -0.7, 0.24),
    tie_rod_inner=(0.1, -0.255, 0.195),
    wheel_centre=(0.0, -0.8, 0.28),
    spin_axis_inner=(0.0, -0.7, 0.28),
    pushrod_outer=(0.0, -0.68, 0.17),
    pushrod_inner=(0.0856, -0.1561, 0.6156),
    rocker_pivot=(0.05, -0.12, 0.58),
    damper_rocker=(0.0359, -0.025, 0.5941),
    damper_chassis=(-0.1389, -0.0624, 0.4194),
    heave_spring_rocker=(0.1349, -0.12, 0.6224),
    heave_damper_rocker=(0.1541, -0.0977, 0.5992),
    drop_link_rocker=(0.0146, -0.07, 0.6154),
    arb_arm_end=(-0.0561, -0.07, 0.5446),
    arb_pivot=(0.0139, -0.07, 0.5446),
    rocker_axis=(-0.7071, 0.0, 0.7071),
    arb_axis=(0, 1, 0),
    rack_axis=(0, 1, 0),
    pushrod_on="upright",
)
REAR_LEFT = CornerHardpoints(
    lower_front_pivot=(2.63, -0.18, 0.12),
    lower_rear_pivot=(3.03, -0.18, 0.13),
    upper_front_pivot=(2.65, -0.26, 0.38),
    upper_rear_pivot=(3.01, -0.26, 0.37),
    lower_ball_joint=(2.89, -0.69, 0.14),
    upper_ball_joint=(2.87, -0.66, 0.44),
    tie_rod_outer=(3.01, -0.68, 0.25),
    tie_rod_inner=(3.01, -0.234, 0.215),
    wheel_centre=(2.88, -0.775, 0.3),
    spin_axis_inner=(2.88, -0.675, 0.3),
    pushrod_outer=(2.87, -0.63, 0.16),
    pushrod_inner=(2.806, -0.1424, 0.5633),
    rocker_pivot=(2.78, -0.11, 0.52),
    damper_rocker=(2.7629, -0.015, 0.5303),
    damper_chassis=(2.6357, -0.0524, 0.3183),
    heave_spring_rocker=(2.852, -0.11, 0.5817),
    heave_damper_rocker=(2.8763, -0.0877, 0.5639),
    drop_link_rocker=(2.7371, -0.06, 0.5457),
    arb_arm_end=(2.6857, -0.06, 0.46),
    arb_pivot=(2.7557, -0.06, 0.46),
    rocker_axis=(-0.8575, 0.0, 0.5145),
    arb_axis=(0, 1, 0),
    rack_axis=(0, 0, 0),
    pushrod_on="lower_wishbone",
)

AXLES = {
    "front": AxleKinematics(
        "front",
        FRONT_LEFT,
        SweepRange(
            wheel_travel_min_m=-0.030,
            wheel_travel_max_m=0.030,
            rack_travel_min_m=-0.044,
            rack_travel_max_m=0.044,
            steer_steps=5,
            opposite_steps=5,
            ramp_points=61,
        ),
    ),
    "rear": AxleKinematics(
        "rear",
        REAR_LEFT,
        SweepRange(
            wheel_travel_min_m=-0.030, wheel_travel_max_m=0.030, steer_steps=1, opposite_steps=5, ramp_points=61
        ),
    ),
}
